//! Synthetic volumes, scenes and renderers for the closed-form and renderer tests: float
//! channels given by a function, plain materials, a scene of them lit along a direction.

use glam::DVec3;
use sfpview::illumination::{IllumMethod, IllumOptions};
use sfpview::render::{Counters, Image, Model, Renderer};
use sfpview::scene::{Absorb, Camera, ChannelStyle, Light, MaterialStyle, Scene, ViewGeometry};
use sfpview::viewing::Interp;
use sfpview::volume::{Channel, ChannelData, ChannelKind, SourceInfo, Volume};
use std::sync::Arc;

/// A volume of float channels, each given by `f(i, j, k)`.
pub fn volume(
    dims: [usize; 3],
    spacing_um: [f64; 3],
    channels: &[&dyn Fn(usize, usize, usize) -> f32],
) -> Volume {
    let mut chans = Vec::new();
    for f in channels {
        let mut data = Vec::with_capacity(dims.iter().product());
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    data.push(f(i, j, k));
                }
            }
        }
        chans.push(Channel {
            name: None,
            kind: ChannelKind::Grey,
            data: ChannelData::F32(data),
        });
    }
    Volume {
        dims,
        voxel_size_um: Some(spacing_um),
        channels: chans,
        source: SourceInfo::generated(),
    }
}

/// A material.
pub fn material(color: [f64; 3], scatter: f64, ex: f64, em: f64) -> MaterialStyle {
    MaterialStyle {
        color,
        scatter,
        absorb_ex: Absorb::Scalar(ex),
        absorb_em: Absorb::Scalar(em),
        visible: true,
    }
}

/// A scene of grey channels with window `[0, 1]`, light along `light`, camera along +z.
pub fn scene(materials: Vec<MaterialStyle>, light: DVec3) -> Scene {
    Scene {
        channels: materials
            .into_iter()
            .map(|material| ChannelStyle {
                window: [0.0, 1.0],
                material,
            })
            .collect(),
        labels: None,
        light: Light {
            direction: light.normalize_or_zero(),
            intensity: 1.0,
        },
        camera: Camera {
            width: 32,
            height: 32,
            ..Camera::default()
        },
        exposure: 1.0,
        background: [0.0; 3],
        table: None,
        probe: None,
    }
}

/// A renderer of `scene` on `volume`.
pub fn renderer(volume: &Volume, scene: &Scene, illum: IllumMethod, interp: Interp) -> Renderer {
    let options = IllumOptions {
        method: illum,
        ..IllumOptions::default()
    };
    let model = Model::new(
        Arc::new(volume.clone()),
        scene.clone(),
        options,
        Arc::new(Counters::default()),
    )
    .expect("test model");
    Renderer::new(Arc::new(model), &scene.camera, interp).expect("test renderer")
}

/// The linear value of pixel `(px, py)`.
pub fn pixel(image: &Image, px: u32, py: u32) -> [f32; 3] {
    image.rgb[(py * image.width + px) as usize]
}

/// The pixel a world point projects into.
pub fn pixel_of(scene: &Scene, volume: &Volume, p_world: DVec3) -> (u32, u32) {
    let g = ViewGeometry::new(&scene.camera, volume.extent_um());
    let (x, y) = g.project(p_world);
    (x.floor() as u32, y.floor() as u32)
}
