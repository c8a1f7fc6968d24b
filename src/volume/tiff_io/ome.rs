//! OME-TIFF metadata: the OME-XML in the first page's ImageDescription.
//!
//! Only the first `Image` (series 0) is read: its `Pixels` sizes and `DimensionOrder`, the
//! physical voxel size with units (SPEC §1: µm when no unit is given, an absent size is 1 µm),
//! the channel names, and the `TiffData` elements that map planes to IFDs.

use super::units::um_per_unit;
use crate::error::LoadError;

/// Is this an OME-XML description?
pub fn is_ome(description: &str) -> bool {
    let d = description.trim_start();
    (d.starts_with("<?xml") || d.starts_with("<OME")) && d.contains("<OME")
}

/// One `TiffData` element: planes starting at (`first_z`, `first_c`, `first_t`) stored in
/// `plane_count` consecutive IFDs from `ifd`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TiffData {
    pub ifd: usize,
    pub first_z: usize,
    pub first_c: usize,
    pub first_t: usize,
    /// `None`: the OME default (all remaining IFDs when no IFD is named, else 1).
    pub plane_count: Option<usize>,
    /// `IFD` attribute present.
    pub ifd_given: bool,
}

/// What the OME-XML says about series 0.
#[derive(Clone, Debug, PartialEq)]
pub struct OmeMeta {
    pub size_x: usize,
    pub size_y: usize,
    pub size_z: usize,
    /// Samples counted as channels (an RGB channel with 3 samples counts 3).
    pub size_c: usize,
    pub size_t: usize,
    /// The three letters after `XY`, fastest first, e.g. `ZCT`.
    pub order: [u8; 3],
    /// `PhysicalSizeX/Y/Z` in µm; `None` when the file gives none of them.
    pub voxel_size_um: Option<[f64; 3]>,
    /// The unit of `PhysicalSizeX` as written (for display).
    pub unit: Option<String>,
    /// `Channel Name` per `Channel` element, in order.
    pub channel_names: Vec<Option<String>>,
    /// `Channel SamplesPerPixel` per `Channel` element (1 when absent).
    pub channel_samples: Vec<usize>,
    pub tiff_data: Vec<TiffData>,
}

/// Largest plausible size along one OME axis.
const MAX_SIZE: usize = 1 << 31;

/// Parse the OME-XML of an OME-TIFF; `file_name` is the name of the file being read (a
/// `TiffData` whose `UUID FileName` names another file is a multi-file set, not supported).
pub fn parse(xml: &str, file_name: Option<&str>) -> Result<OmeMeta, LoadError> {
    let doc = roxmltree::Document::parse(xml)
        .map_err(|e| LoadError::Malformed(format!("OME-XML: {e}")))?;
    let image = doc
        .descendants()
        .find(|n| n.has_tag_name_local("Image"))
        .ok_or_else(|| LoadError::Malformed("OME-XML has no Image element".to_owned()))?;
    let pixels = image
        .children()
        .find(|n| n.has_tag_name_local("Pixels"))
        .ok_or_else(|| LoadError::Malformed("OME-XML Image has no Pixels element".to_owned()))?;

    let size_x = size(pixels, "SizeX", true)?;
    let size_y = size(pixels, "SizeY", true)?;
    let size_z = size(pixels, "SizeZ", false)?;
    let size_c = size(pixels, "SizeC", false)?;
    let size_t = size(pixels, "SizeT", false)?;
    let order = parse_order(pixels.attribute("DimensionOrder").unwrap_or("XYZCT"))?;
    let (voxel_size_um, unit) = voxel_size(pixels)?;
    let (channel_names, channel_samples) = channels(pixels);
    let tiff_data = tiff_data(pixels, file_name)?;
    Ok(OmeMeta {
        size_x,
        size_y,
        size_z,
        size_c,
        size_t,
        order,
        voxel_size_um,
        unit,
        channel_names,
        channel_samples,
        tiff_data,
    })
}

/// A `Size*` attribute of `Pixels`: 1..=[`MAX_SIZE`]; 1 when absent and not `required`.
fn size(pixels: roxmltree::Node<'_, '_>, name: &str, required: bool) -> Result<usize, LoadError> {
    match pixels.attribute(name) {
        Some(v) => v
            .trim()
            .parse::<usize>()
            .ok()
            .filter(|&n| (1..=MAX_SIZE).contains(&n))
            .ok_or_else(|| LoadError::Malformed(format!("OME-XML {name}=\"{v}\""))),
        None if required => Err(LoadError::Malformed(format!(
            "OME-XML Pixels has no {name}"
        ))),
        None => Ok(1),
    }
}

/// The voxel size in µm and the unit of `PhysicalSizeX` as written. Physical sizes are in µm
/// when no unit is given; an absent size is 1 µm; none at all: no voxel size.
fn voxel_size(
    pixels: roxmltree::Node<'_, '_>,
) -> Result<(Option<[f64; 3]>, Option<String>), LoadError> {
    let physical = |axis: &str| -> Result<Option<f64>, LoadError> {
        let Some(v) = pixels.attribute(format!("PhysicalSize{axis}").as_str()) else {
            return Ok(None);
        };
        let value = v
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x > 0.0)
            .ok_or_else(|| LoadError::Malformed(format!("OME-XML PhysicalSize{axis}=\"{v}\"")))?;
        let unit = pixels
            .attribute(format!("PhysicalSize{axis}Unit").as_str())
            .unwrap_or("µm");
        let factor = um_per_unit(unit).ok_or_else(|| {
            LoadError::Unsupported(format!("OME-XML PhysicalSize{axis}Unit=\"{unit}\""))
        })?;
        Ok(Some(value * factor))
    };
    let (px, py, pz) = (physical("X")?, physical("Y")?, physical("Z")?);
    let voxel_size_um = (px.is_some() || py.is_some() || pz.is_some())
        .then(|| [px.unwrap_or(1.0), py.unwrap_or(1.0), pz.unwrap_or(1.0)]);
    let unit = px.map(|_| {
        pixels
            .attribute("PhysicalSizeXUnit")
            .unwrap_or("µm")
            .to_owned()
    });
    Ok((voxel_size_um, unit))
}

/// `Channel Name` and `Channel SamplesPerPixel` (1 when absent) per `Channel` element.
fn channels(pixels: roxmltree::Node<'_, '_>) -> (Vec<Option<String>>, Vec<usize>) {
    let mut channel_names = Vec::new();
    let mut channel_samples = Vec::new();
    for ch in pixels
        .children()
        .filter(|n| n.has_tag_name_local("Channel"))
    {
        channel_names.push(
            ch.attribute("Name")
                .map(str::trim)
                .filter(|s| !s.is_empty())
                .map(str::to_owned),
        );
        let spp = ch
            .attribute("SamplesPerPixel")
            .and_then(|v| v.trim().parse::<usize>().ok())
            .filter(|&n| (1..=64).contains(&n))
            .unwrap_or(1);
        channel_samples.push(spp);
    }
    (channel_names, channel_samples)
}

/// The `TiffData` elements; one naming another file than `file_name` is refused.
fn tiff_data(
    pixels: roxmltree::Node<'_, '_>,
    file_name: Option<&str>,
) -> Result<Vec<TiffData>, LoadError> {
    let mut tiff_data = Vec::new();
    for td in pixels
        .children()
        .filter(|n| n.has_tag_name_local("TiffData"))
    {
        if let Some(uuid) = td.children().find(|n| n.has_tag_name_local("UUID")) {
            let other = uuid.attribute("FileName").map(str::trim);
            if let (Some(other), Some(own)) = (other, file_name)
                && !other.is_empty()
                && other != own
            {
                return Err(LoadError::Unsupported(format!(
                    "multi-file OME-TIFF (planes stored in {other})"
                )));
            }
        }
        let attr = |name: &str| -> Result<Option<usize>, LoadError> {
            td.attribute(name)
                .map(|v| {
                    v.trim()
                        .parse::<usize>()
                        .ok()
                        .filter(|&n| n <= MAX_SIZE)
                        .ok_or_else(|| {
                            LoadError::Malformed(format!("OME-XML TiffData {name}=\"{v}\""))
                        })
                })
                .transpose()
        };
        tiff_data.push(TiffData {
            ifd: attr("IFD")?.unwrap_or(0),
            ifd_given: td.attribute("IFD").is_some(),
            first_z: attr("FirstZ")?.unwrap_or(0),
            first_c: attr("FirstC")?.unwrap_or(0),
            first_t: attr("FirstT")?.unwrap_or(0),
            plane_count: attr("PlaneCount")?,
        });
    }
    Ok(tiff_data)
}

/// `XYZCT` → `[Z, C, T]`: the axes after X and Y, fastest first.
fn parse_order(order: &str) -> Result<[u8; 3], LoadError> {
    let b = order.trim().as_bytes();
    let bad = || LoadError::Malformed(format!("OME-XML DimensionOrder=\"{order}\""));
    if b.len() != 5 || !b[..2].eq_ignore_ascii_case(b"XY") {
        return Err(bad());
    }
    let mut o = [
        b[2].to_ascii_uppercase(),
        b[3].to_ascii_uppercase(),
        b[4].to_ascii_uppercase(),
    ];
    let mut sorted = o;
    sorted.sort_unstable();
    if &sorted != b"CTZ" {
        return Err(bad());
    }
    o.iter_mut().for_each(|c| *c = c.to_ascii_uppercase());
    Ok(o)
}

impl OmeMeta {
    /// Samples per channel plane of the TIFF pages (1, or 3 for an RGB channel).
    pub fn samples_per_plane(&self) -> usize {
        self.channel_samples.first().copied().unwrap_or(1)
    }

    /// Planes along C: `SizeC` divided by the samples each plane holds.
    pub fn plane_channels(&self) -> usize {
        (self.size_c / self.samples_per_plane()).max(1)
    }

    /// Linear plane index of (`z`, `c`, `t`) in `DimensionOrder` (`c` counts planes, not samples).
    pub fn plane_index(&self, z: usize, c: usize, t: usize) -> usize {
        let mut index = 0;
        let mut stride = 1;
        for axis in self.order {
            let (coord, size) = match axis {
                b'Z' => (z, self.size_z),
                b'C' => (c, self.plane_channels()),
                _ => (t, self.size_t),
            };
            index += coord * stride;
            stride *= size;
        }
        index
    }

    /// Total planes: Z · C-planes · T.
    pub fn plane_count(&self) -> usize {
        self.size_z
            .saturating_mul(self.plane_channels())
            .saturating_mul(self.size_t)
    }

    /// The IFD holding each plane (indexed by [`Self::plane_index`]), from the `TiffData`
    /// elements; `ifd_count` is the number of IFDs in the file (for the OME defaults). Planes no
    /// element covers are `None`. Without any `TiffData`, plane `i` is IFD `i`.
    pub fn plane_ifds(&self, ifd_count: usize) -> Vec<Option<usize>> {
        let n = self.plane_count();
        let mut map = vec![None; n];
        if self.tiff_data.is_empty() {
            for (i, m) in map.iter_mut().enumerate().take(ifd_count) {
                *m = Some(i);
            }
            return map;
        }
        for td in &self.tiff_data {
            let start = self.plane_index(td.first_z, td.first_c, td.first_t);
            let count = td.plane_count.unwrap_or(if td.ifd_given {
                1
            } else {
                ifd_count.saturating_sub(td.ifd)
            });
            for k in 0..count.min(n.saturating_sub(start)) {
                map[start + k] = Some(td.ifd + k);
            }
        }
        map
    }
}

/// Local-name matching, whatever namespace the OME schema version uses.
trait LocalName {
    fn has_tag_name_local(&self, name: &str) -> bool;
}

impl LocalName for roxmltree::Node<'_, '_> {
    fn has_tag_name_local(&self, name: &str) -> bool {
        self.is_element() && self.tag_name().name() == name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?><OME xmlns="http://www.openmicroscopy.org/Schemas/OME/2016-06"><Image ID="Image:0"><Pixels ID="Pixels:0" DimensionOrder="XYCZT" Type="uint16" SizeX="10" SizeY="8" SizeC="2" SizeZ="3" SizeT="4" PhysicalSizeX="200" PhysicalSizeXUnit="nm" PhysicalSizeY="0.2" PhysicalSizeZ="1.5"><Channel ID="Channel:0:0" Name="DAPI" SamplesPerPixel="1"/><Channel ID="Channel:0:1" Name="GFP"/><TiffData IFD="0" PlaneCount="24"/></Pixels></Image></OME>"#;

    #[test]
    fn sizes_units_names_and_order() {
        assert!(is_ome(XML));
        let m = parse(XML, Some("x.ome.tif")).unwrap();
        assert_eq!(
            (m.size_x, m.size_y, m.size_z, m.size_c, m.size_t),
            (10, 8, 3, 2, 4)
        );
        assert_eq!(&m.order, b"CZT");
        let v = m.voxel_size_um.unwrap();
        assert!((v[0] - 0.2).abs() < 1e-12);
        assert_eq!(v[1..], [0.2, 1.5]);
        assert_eq!(
            m.channel_names,
            vec![Some("DAPI".into()), Some("GFP".into())]
        );
        // C fastest: plane (z=1, c=1, t=0) is 1 + 2·1 = 3.
        assert_eq!(m.plane_index(1, 1, 0), 3);
        let map = m.plane_ifds(24);
        assert_eq!(map[3], Some(3));
        assert_eq!(map.len(), 24);
    }

    #[test]
    fn tiffdata_per_plane_and_missing_sizes() {
        let xml = r#"<OME><Image><Pixels DimensionOrder="XYZCT" SizeX="4" SizeY="4" SizeZ="2" SizeC="2"><TiffData FirstC="1" FirstZ="0" IFD="0" PlaneCount="2"/><TiffData FirstC="0" FirstZ="0" IFD="2" PlaneCount="2"/></Pixels></Image></OME>"#;
        let m = parse(xml, None).unwrap();
        assert_eq!(m.voxel_size_um, None);
        let map = m.plane_ifds(4);
        // Z fastest: (z, c) → z + 2c.
        assert_eq!(map, vec![Some(2), Some(3), Some(0), Some(1)]);
    }

    #[test]
    fn bad_order_is_an_error() {
        let xml =
            r#"<OME><Image><Pixels DimensionOrder="XYZZT" SizeX="4" SizeY="4"/></Image></OME>"#;
        assert!(parse(xml, None).is_err());
        assert!(parse("<OME><broken", None).is_err());
    }
}
