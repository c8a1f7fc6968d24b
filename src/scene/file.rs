//! The scene file's shape (SPEC §7) as serde reads it: one struct per section, every key
//! optional, unknown keys refused (`deny_unknown_fields`).
//!
//! These types say only what *kind* of JSON value each key holds (a number, a list of three
//! numbers, an object, …); what the values may be (ranges, `lo < hi`, a non-zero light
//! direction, a label channel that exists) is the validation pass's job
//! ([`super::validate`]). A key whose value has the wrong kind fails here, with a message in
//! the words of the validation pass ("expected a number, found a string"), and
//! `serde_path_to_error` gives its key path.
//!
//! Three wrappers make serde's derive strict where it is lenient by default:
//! * [`Given`] — an absent key is `Given(None)`, but `null` is a value (most keys refuse it;
//!   [`Nullable`] takes it), where `Option` would take `null` for absence;
//! * [`Object`] — a section must be a JSON object (derive also accepts a list of the fields
//!   in order);
//! * [`Materials`] — `labels.materials` refuses a duplicate key (a map would keep the last).

use serde::Deserialize;
use serde::de::{self, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::fmt;
use std::marker::PhantomData;

// ---------------------------------------------------------------------------------------
// The sections.

/// The whole file.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneFile {
    pub channels: Given<List<Object<ChannelFile>>>,
    pub labels: Given<Nullable<Object<LabelsFile>>>,
    pub light: Given<Object<LightFile>>,
    pub camera: Given<Object<CameraFile>>,
    pub exposure: Given<Num>,
    pub background: Given<Nums<3>>,
    pub table: Given<Nullable<Object<TableFile>>>,
    pub probe: Given<Nullable<Object<ProbeFile>>>,
}

/// `channels[i]`: a grey channel's window and material.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelFile {
    pub window: Given<Nums<2>>,
    pub color: Given<Nums<3>>,
    pub scatter: Given<Num>,
    pub absorb_ex: Given<AbsorbFile>,
    pub absorb_em: Given<AbsorbFile>,
    pub visible: Given<Flag>,
}

/// `labels`.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabelsFile {
    pub channel: Given<Num>,
    pub materials: Given<Materials>,
}

/// `labels.materials."VALUE"`: one label value's material.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialFile {
    pub color: Given<Nums<3>>,
    pub scatter: Given<Num>,
    pub absorb_ex: Given<AbsorbFile>,
    pub absorb_em: Given<AbsorbFile>,
    pub visible: Given<Flag>,
}

/// `light`.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LightFile {
    pub direction: Given<Nums<3>>,
    pub intensity: Given<Num>,
}

/// `camera`; also what the command line's camera options fill in (their rules are the
/// keys' rules, [`super::validate::camera`]).
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraFile {
    pub yaw: Given<Num>,
    pub pitch: Given<Num>,
    pub zoom: Given<Num>,
    pub pan_x: Given<Num>,
    pub pan_y: Given<Num>,
    pub width: Given<Num>,
    pub height: Given<Num>,
}

/// `table`.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TableFile {
    pub gap: Given<Num>,
    pub extent: Given<Num>,
    pub albedo: Given<Albedo>,
    pub mirror: Given<Num>,
}

/// `probe`: the segment and its material (the material keys written out: serde's `flatten`
/// does not work with `deny_unknown_fields`).
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProbeFile {
    pub a: Given<Nums<3>>,
    pub b: Given<Nullable<Nums<3>>>,
    pub radius: Given<Num>,
    pub color: Given<Nums<3>>,
    pub scatter: Given<Num>,
    pub absorb_ex: Given<AbsorbFile>,
    pub absorb_em: Given<AbsorbFile>,
    pub visible: Given<Flag>,
}

/// The five material keys of a channel, a label material or the probe, borrowed.
#[derive(Clone, Copy, Debug)]
pub struct MaterialKeys<'a> {
    pub color: &'a Given<Nums<3>>,
    pub scatter: &'a Given<Num>,
    pub absorb_ex: &'a Given<AbsorbFile>,
    pub absorb_em: &'a Given<AbsorbFile>,
    pub visible: &'a Given<Flag>,
}

macro_rules! material_keys {
    ($($t:ty),*) => {$(
        impl $t {
            /// Its material keys.
            pub fn material(&self) -> MaterialKeys<'_> {
                MaterialKeys {
                    color: &self.color,
                    scatter: &self.scatter,
                    absorb_ex: &self.absorb_ex,
                    absorb_em: &self.absorb_em,
                    visible: &self.visible,
                }
            }
        }
    )*};
}

material_keys!(ChannelFile, MaterialFile, ProbeFile);

// ---------------------------------------------------------------------------------------
// The wrappers.

/// A key's value when the file gives the key; `Given(None)` when it is absent. `null` is a
/// value here, handed to `T` (which refuses it unless it is [`Nullable`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Given<T>(pub Option<T>);

impl<T> Default for Given<T> {
    fn default() -> Self {
        Self(None)
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Given<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        T::deserialize(d).map(|v| Self(Some(v)))
    }
}

impl From<Option<f64>> for Given<Num> {
    /// A command-line option's value as a key's.
    fn from(v: Option<f64>) -> Self {
        Self(v.map(Num))
    }
}

/// `null` (none: no table, no probe, no label channel, a probe point) or a `T`.
#[derive(Clone, Debug, PartialEq)]
pub enum Nullable<T> {
    Null,
    Value(T),
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Nullable<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct NullableVisitor<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for NullableVisitor<T> {
            type Value = Nullable<T>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("null or a value")
            }
            fn visit_none<E>(self) -> Result<Self::Value, E> {
                Ok(Nullable::Null)
            }
            fn visit_unit<E>(self) -> Result<Self::Value, E> {
                Ok(Nullable::Null)
            }
            fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
                T::deserialize(d).map(Nullable::Value)
            }
        }
        d.deserialize_option(NullableVisitor(PhantomData))
    }
}

/// A JSON object read into `T` (a derived section).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Object<T>(pub T);

impl<'de, T: Deserialize<'de>> Shape<'de> for Object<T> {
    const EXPECTED: &'static str = "an object";
    fn from_map<A: MapAccess<'de>>(map: A) -> Result<Self, A::Error> {
        T::deserialize(de::value::MapAccessDeserializer::new(map)).map(Object)
    }
}

/// A JSON list of `T`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct List<T>(pub Vec<T>);

impl<'de, T: Deserialize<'de>> Shape<'de> for List<T> {
    const EXPECTED: &'static str = "a list";
    fn from_seq<A: SeqAccess<'de>>(mut seq: A) -> Result<Self, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element()? {
            items.push(item);
        }
        Ok(Self(items))
    }
}

/// `labels.materials`: label keys (strings, checked by the validation pass) in file order,
/// a duplicate key refused.
#[derive(Debug, Default)]
pub struct Materials(pub Vec<(String, Object<MaterialFile>)>);

impl<'de> Shape<'de> for Materials {
    const EXPECTED: &'static str = "an object";
    fn from_map<A: MapAccess<'de>>(mut map: A) -> Result<Self, A::Error> {
        let mut entries: Vec<(String, Object<MaterialFile>)> = Vec::new();
        let mut seen = std::collections::HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            if !seen.insert(key.clone()) {
                return Err(de::Error::custom(format!("duplicate key `{key}`")));
            }
            let value = map.next_value()?;
            entries.push((key, value));
        }
        Ok(Self(entries))
    }
}

// ---------------------------------------------------------------------------------------
// The values.

/// A JSON number (always finite: JSON has no NaN or infinity, and a literal too large for
/// an f64 is a syntax error).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Num(pub f64);

impl<'de> Shape<'de> for Num {
    const EXPECTED: &'static str = "a number";
    fn from_number<E: de::Error>(v: f64) -> Result<Self, E> {
        Ok(Self(v))
    }
}

/// `true` or `false`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flag(pub bool);

impl<'de> Shape<'de> for Flag {
    const EXPECTED: &'static str = "true or false";
    fn from_bool<E: de::Error>(v: bool) -> Result<Self, E> {
        Ok(Self(v))
    }
}

/// A list of exactly `N` numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nums<const N: usize>(pub [f64; N]);

impl<'de, const N: usize> Shape<'de> for Nums<N> {
    const EXPECTED: &'static str = "a list of numbers";
    fn refusal(found: &str) -> String {
        format!("expected a list of {N} numbers, found {found}")
    }
    fn from_seq<A: SeqAccess<'de>>(seq: A) -> Result<Self, A::Error> {
        let items = numbers_in(seq)?;
        if items.len() != N {
            return Err(de::Error::custom(format!(
                "expected a list of {N} numbers, found {} entries",
                items.len()
            )));
        }
        let mut out = [0.0; N];
        for (o, item) in out.iter_mut().zip(&items) {
            *o = item.map_err(|_| de::Error::custom(format!("expected a list of {N} numbers")))?;
        }
        Ok(Self(out))
    }
}

/// `absorb_ex` / `absorb_em`: one number, or a list with one per material (SPEC §3).
#[derive(Clone, Debug, PartialEq)]
pub enum AbsorbFile {
    Scalar(f64),
    List(Vec<f64>),
}

impl<'de> Shape<'de> for AbsorbFile {
    const EXPECTED: &'static str = "a number or a list of numbers";
    fn from_number<E: de::Error>(v: f64) -> Result<Self, E> {
        Ok(Self::Scalar(v))
    }
    fn from_seq<A: SeqAccess<'de>>(seq: A) -> Result<Self, A::Error> {
        let items = numbers_in(seq)?;
        if items.is_empty() {
            return Err(de::Error::custom(
                "expected a number or a list of one number per material, found an empty list",
            ));
        }
        let mut list = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            match item {
                Ok(v) => list.push(*v),
                Err(found) => {
                    return Err(de::Error::custom(format!(
                        "entry {i}: expected a number, found {found}"
                    )));
                }
            }
        }
        Ok(Self::List(list))
    }
}

/// `table.albedo`: one grey number or an RGB list.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Albedo {
    Grey(f64),
    Rgb([f64; 3]),
}

impl<'de> Shape<'de> for Albedo {
    const EXPECTED: &'static str = "a number or a list of 3 numbers";
    fn refusal(found: &str) -> String {
        Nums::<3>::refusal(found)
    }
    fn from_number<E: de::Error>(v: f64) -> Result<Self, E> {
        Ok(Self::Grey(v))
    }
    fn from_seq<A: SeqAccess<'de>>(seq: A) -> Result<Self, A::Error> {
        Nums::<3>::from_seq(seq).map(|Nums(rgb)| Self::Rgb(rgb))
    }
}

/// The entries of a list, each a number or the kind of value it is instead ("a string").
/// Entries are read whole (`IgnoredAny`), so a bad one fails the list, not a path inside it.
fn numbers_in<'de, A: SeqAccess<'de>>(
    mut seq: A,
) -> Result<Vec<Result<f64, &'static str>>, A::Error> {
    let mut items = Vec::new();
    while let Some(Entry(item)) = seq.next_element()? {
        items.push(item);
    }
    Ok(items)
}

/// One list entry: a number, or the kind of value found.
struct Entry(Result<f64, &'static str>);

impl<'de> Shape<'de> for Entry {
    const EXPECTED: &'static str = "a value";
    fn from_number<E: de::Error>(v: f64) -> Result<Self, E> {
        Ok(Self(Ok(v)))
    }
    fn from_bool<E: de::Error>(_: bool) -> Result<Self, E> {
        Ok(Self(Err(BOOLEAN)))
    }
    fn from_null<E: de::Error>() -> Result<Self, E> {
        Ok(Self(Err(NULL)))
    }
    fn from_string<E: de::Error>() -> Result<Self, E> {
        Ok(Self(Err(STRING)))
    }
    fn from_seq<A: SeqAccess<'de>>(mut seq: A) -> Result<Self, A::Error> {
        while seq.next_element::<IgnoredAny>()?.is_some() {}
        Ok(Self(Err(LIST)))
    }
    fn from_map<A: MapAccess<'de>>(mut map: A) -> Result<Self, A::Error> {
        while map.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
        Ok(Self(Err(OBJECT)))
    }
}

// ---------------------------------------------------------------------------------------
// One visitor for every value type: each accepts some kinds of JSON value and refuses the
// others with "expected …, found …".

const NULL: &str = "null";
const BOOLEAN: &str = "a boolean";
const NUMBER: &str = "a number";
const STRING: &str = "a string";
const LIST: &str = "a list";
const OBJECT: &str = "an object";

/// A value type read from the JSON kinds it accepts; every other kind is refused with
/// [`Shape::refusal`].
trait Shape<'de>: Sized {
    /// What the key takes, for the refusal ("a number").
    const EXPECTED: &'static str;

    /// The message for a value of kind `found` ("a string").
    fn refusal(found: &str) -> String {
        format!("expected {}, found {found}", Self::EXPECTED)
    }

    fn refuse<E: de::Error>(found: &str) -> Result<Self, E> {
        Err(E::custom(Self::refusal(found)))
    }

    fn from_null<E: de::Error>() -> Result<Self, E> {
        Self::refuse(NULL)
    }

    fn from_bool<E: de::Error>(_: bool) -> Result<Self, E> {
        Self::refuse(BOOLEAN)
    }

    fn from_number<E: de::Error>(_: f64) -> Result<Self, E> {
        Self::refuse(NUMBER)
    }

    fn from_string<E: de::Error>() -> Result<Self, E> {
        Self::refuse(STRING)
    }

    fn from_seq<A: SeqAccess<'de>>(_: A) -> Result<Self, A::Error> {
        Self::refuse(LIST)
    }

    fn from_map<A: MapAccess<'de>>(_: A) -> Result<Self, A::Error> {
        Self::refuse(OBJECT)
    }
}

/// The visitor of a [`Shape`].
struct ShapeVisitor<T>(PhantomData<T>);

impl<'de, T: Shape<'de>> Visitor<'de> for ShapeVisitor<T> {
    type Value = T;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(T::EXPECTED)
    }

    fn visit_unit<E: de::Error>(self) -> Result<T, E> {
        T::from_null()
    }

    fn visit_none<E: de::Error>(self) -> Result<T, E> {
        T::from_null()
    }

    fn visit_bool<E: de::Error>(self, v: bool) -> Result<T, E> {
        T::from_bool(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<T, E> {
        T::from_number(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<T, E> {
        T::from_number(v as f64)
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<T, E> {
        T::from_number(v)
    }

    fn visit_str<E: de::Error>(self, _: &str) -> Result<T, E> {
        T::from_string()
    }

    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<T, A::Error> {
        T::from_seq(seq)
    }

    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
        T::from_map(map)
    }
}

/// `Deserialize` for a [`Shape`]: any JSON value, to the shape's visitor.
macro_rules! deserialize_by_shape {
    ($($t:ty),*) => {$(
        impl<'de> Deserialize<'de> for $t {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                d.deserialize_any(ShapeVisitor(PhantomData))
            }
        }
    )*};
}

deserialize_by_shape!(Materials, Num, Flag, AbsorbFile, Albedo, Entry);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Object<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ShapeVisitor(PhantomData))
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for List<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ShapeVisitor(PhantomData))
    }
}

impl<'de, const N: usize> Deserialize<'de> for Nums<N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ShapeVisitor(PhantomData))
    }
}
