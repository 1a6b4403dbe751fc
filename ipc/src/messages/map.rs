//! Maps on the wire: a [`MapHeader`] (the grid's size, resolution and origin) as the user
//! header of a `[u8]` sample whose payload is `rgb | sem | occ`, row-major. Everything a
//! header says is checked before the payload is read: sizes with checked arithmetic and a
//! bound on each side, finite and positive scales.

use super::{now_ns, MessageError};
use iceoryx2::prelude::ZeroCopySend;
use image::{GrayImage, RgbImage};
use navone_runtime::map::{MapMeta, TopDownMap};

/// Longest side of a map on the wire, cells (a 400 m building at 0.05 m).
pub const MAX_MAP_SIDE: u32 = 8192;

/// The user header of a map sample; the payload is `rgb | sem | occ`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("navone::MapHeader/v2")]
#[repr(C)]
pub struct MapHeader {
    /// `CLOCK_MONOTONIC`, ns.
    pub stamp_ns: u64,
    /// Increases whenever the map changes.
    pub seq: u64,
    pub meters_per_pixel: f64,
    pub origin_x: f64,
    pub origin_z: f64,
    pub floor_y: f64,
    pub width: u32,
    pub height: u32,
}

impl MapHeader {
    pub fn new(meta: &MapMeta, seq: u64) -> Self {
        Self {
            stamp_ns: now_ns(),
            seq,
            meters_per_pixel: meta.meters_per_pixel,
            origin_x: meta.origin_x,
            origin_z: meta.origin_z,
            floor_y: meta.floor_y,
            width: meta.width,
            height: meta.height,
        }
    }

    /// Payload bytes of a map with this header; `None` when the size is out of bounds.
    pub fn payload_len(&self) -> Option<usize> {
        map_payload_len(self.width, self.height)
    }

    pub fn meta(&self) -> MapMeta {
        MapMeta {
            meters_per_pixel: self.meters_per_pixel,
            origin_x: self.origin_x,
            origin_z: self.origin_z,
            width: self.width,
            height: self.height,
            floor_y: self.floor_y,
        }
    }

    /// Checks what the header says, before any byte of the payload is read.
    pub fn validate(&self) -> Result<usize, MessageError> {
        let bad = |problem: String| MessageError::Invalid {
            what: "map header",
            problem,
        };
        let len = self.payload_len().ok_or_else(|| {
            bad(format!(
                "{}×{} cells; expected 1 to {MAX_MAP_SIDE} on each side",
                self.width, self.height
            ))
        })?;
        if !(self.meters_per_pixel.is_finite() && self.meters_per_pixel > 0.0) {
            return Err(bad(format!(
                "meters_per_pixel {}; expected a positive number",
                self.meters_per_pixel
            )));
        }
        if ![self.origin_x, self.origin_z, self.floor_y]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(bad("origin or floor height not finite".into()));
        }
        Ok(len)
    }
}

/// Bytes of a `width × height` map payload (RGB 3 + semantic 1 + occupancy 1 per cell);
/// `None` for an empty map or a side over [`MAX_MAP_SIDE`].
pub fn map_payload_len(width: u32, height: u32) -> Option<usize> {
    let ok = |s: u32| (1..=MAX_MAP_SIDE).contains(&s);
    (ok(width) && ok(height))
        .then(|| {
            (width as usize)
                .checked_mul(height as usize)?
                .checked_mul(5)
        })
        .flatten()
}

/// Writes `map` as a payload into `out` (exactly [`map_payload_len`] bytes).
pub fn write_map_payload(map: &TopDownMap, out: &mut [u8]) {
    let n = map.width() as usize * map.height() as usize;
    out[..3 * n].copy_from_slice(map.rgb.as_raw());
    out[3 * n..4 * n].copy_from_slice(map.sem.as_raw());
    out[4 * n..5 * n].copy_from_slice(map.occ.as_raw());
}

/// A map payload checked against its header, as its layers `rgb | sem | occ` (no byte
/// copied).
pub fn map_layers<'a>(
    header: &MapHeader,
    payload: &'a [u8],
) -> Result<[&'a [u8]; 3], MessageError> {
    let expected = header.validate()?;
    if payload.len() != expected {
        return Err(MessageError::MapPayloadSize {
            width: header.width,
            height: header.height,
            expected,
            found: payload.len(),
        });
    }
    let n = expected / 5;
    Ok([&payload[..3 * n], &payload[3 * n..4 * n], &payload[4 * n..]])
}

/// Reads a map back from a header and its payload, validating both ([`map_layers`]).
pub fn read_map_payload(header: &MapHeader, payload: &[u8]) -> Result<TopDownMap, MessageError> {
    let [rgb, sem, occ] = map_layers(header, payload)?;
    let (w, h) = (header.width, header.height);
    let size = MessageError::MapPayloadSize {
        width: w,
        height: h,
        expected: payload.len(),
        found: payload.len(),
    };
    let rgb = RgbImage::from_raw(w, h, rgb.to_vec());
    let sem = GrayImage::from_raw(w, h, sem.to_vec());
    let occ = GrayImage::from_raw(w, h, occ.to_vec());
    match (rgb, sem, occ) {
        (Some(rgb), Some(sem), Some(occ)) => Ok(TopDownMap::new(header.meta(), rgb, sem, occ)?),
        _ => Err(size),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_payload_round_trips_and_wrong_size_is_refused() {
        let meta = MapMeta {
            meters_per_pixel: 0.05,
            origin_x: -1.0,
            origin_z: 2.0,
            width: 3,
            height: 2,
            floor_y: 0.0,
        };
        let rgb = RgbImage::from_fn(3, 2, |x, y| image::Rgb([x as u8, y as u8, 7]));
        let sem = GrayImage::from_fn(3, 2, |x, _| image::Luma([if x == 0 { 1 } else { 2 }]));
        let occ = GrayImage::from_fn(3, 2, |x, _| image::Luma([[0, 205, 255][x as usize]]));
        let map = TopDownMap::new(meta, rgb, sem, occ).unwrap();
        let header = MapHeader::new(&meta, 4);
        let mut buf = vec![0u8; header.payload_len().unwrap()];
        write_map_payload(&map, &mut buf);
        let back = read_map_payload(&header, &buf).unwrap();
        assert_eq!(back.rgb, map.rgb);
        assert_eq!(back.sem, map.sem);
        assert_eq!(back.occ, map.occ);
        assert_eq!(back.meta, meta);
        assert!(matches!(
            read_map_payload(&header, &buf[1..]),
            Err(MessageError::MapPayloadSize { .. })
        ));
    }

    #[test]
    fn a_header_whose_size_would_wrap_is_refused_before_the_payload_is_read() {
        let mut h = MapHeader {
            meters_per_pixel: 0.05,
            width: 1 << 31,
            height: 1 << 31,
            ..Default::default()
        };
        // 5 · 2^62 wraps in 64 bits: the old check compared the payload with a wrapped size.
        assert!(read_map_payload(&h, &[]).is_err());
        h.width = 0;
        assert!(read_map_payload(&h, &[]).is_err());
        h.width = 2;
        h.height = 2;
        h.meters_per_pixel = f64::NAN;
        let err = read_map_payload(&h, &[0; 20]).unwrap_err().to_string();
        assert!(err.contains("meters_per_pixel NaN"), "{err}");
    }
}
