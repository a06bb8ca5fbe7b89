//! A minimal NumPy `.npy` reader and writer for `(N, 4)` float64 arrays.
//!
//! Written files are format version 1.0: the magic `\x93NUMPY`, version bytes `1 0`, a
//! little-endian `u16` header length, and the header
//! `{'descr': '<f8', 'fortran_order': False, 'shape': (N, 4), }` padded with spaces to a
//! multiple of 64 bytes and ended by `\n`, followed by the `N × 4` values in C (row-major)
//! order, little-endian. `numpy.load` reads them as they are.
//!
//! The reader accepts versions 1.0, 2.0 and 3.0 (`u32` header length) with that dtype and
//! shape only, and names what is wrong otherwise.

use crate::error::Result;
use std::path::Path;

const MAGIC: &[u8] = b"\x93NUMPY";

/// The header of an `(rows, 4)` `<f8` array, padded so that the data starts at a multiple
/// of 64 bytes.
fn header(rows: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, 4), }}");
    let unpadded = MAGIC.len() + 2 + 2 + dict.len() + 1;
    let pad = (64 - unpadded % 64) % 64;
    let mut h = Vec::with_capacity(unpadded + pad);
    h.extend_from_slice(MAGIC);
    h.extend_from_slice(&[1, 0]);
    let len = (dict.len() + pad + 1) as u16;
    h.extend_from_slice(&len.to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h.extend(std::iter::repeat_n(b' ', pad));
    h.push(b'\n');
    h
}

/// The bytes of an `.npy` file holding `rows` as an `(N, 4)` float64 array.
#[must_use]
pub fn to_bytes(rows: &[[f64; 4]]) -> Vec<u8> {
    let mut out = header(rows.len());
    out.reserve(rows.len() * 32);
    for r in rows {
        for x in r {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    out
}

/// Writes `rows` to `path` as `.npy`, atomically.
pub fn write(path: &Path, rows: &[[f64; 4]]) -> Result<()> {
    crate::io::write_atomic(path, |w| write_to(w, rows))
}

/// Writes the `.npy` bytes of `rows` to `w`.
pub(crate) fn write_to(w: &mut dyn std::io::Write, rows: &[[f64; 4]]) -> std::io::Result<()> {
    w.write_all(&header(rows.len()))?;
    for r in rows {
        for x in r {
            w.write_all(&x.to_le_bytes())?;
        }
    }
    Ok(())
}

/// Parses the bytes of an `.npy` file holding an `(N, 4)` `<f8` C-order array.
pub fn parse(bytes: &[u8]) -> std::result::Result<Vec<[f64; 4]>, String> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err("not a NumPy .npy file (bad magic)".into());
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10_usize),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        _ => return Err(format!("unsupported .npy version {major}.{minor} (expected 1.0, 2.0 or 3.0)")),
    };
    let end = start.checked_add(len).filter(|&e| e <= bytes.len()).ok_or("truncated .npy header")?;
    let text = std::str::from_utf8(&bytes[start..end]).map_err(|_| ".npy header is not text")?;
    let dict = text.trim_end_matches(['\n', ' ', '\0']).trim();
    let dict =
        dict.strip_prefix('{').and_then(|d| d.strip_suffix('}')).ok_or_else(|| format!("bad .npy header {dict:?}"))?;
    let descr = value_of(dict, "descr")?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    if descr != "<f8" {
        return Err(format!("dtype {descr:?}, expected '<f8' (little-endian float64)"));
    }
    let fortran = value_of(dict, "fortran_order")?;
    if fortran != "False" {
        return Err(format!("fortran_order = {fortran}, expected False (C order)"));
    }
    let shape = value_of(dict, "shape")?;
    let dims: Vec<&str> = shape
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or_else(|| format!("bad shape {shape}"))?
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    let dims: Vec<usize> =
        dims.iter().map(|d| d.parse::<usize>().map_err(|_| format!("bad shape {shape}"))).collect::<Result<_, _>>()?;
    let rows = match dims.as_slice() {
        [n, 4] => *n,
        _ => return Err(format!("shape {shape}, expected (N, 4) with columns e, v, de, dv")),
    };
    let data = &bytes[end..];
    let want = rows.checked_mul(32).ok_or_else(|| format!("shape {shape} is too large"))?;
    if data.len() != want {
        return Err(format!("shape {shape} needs {want} data bytes, the file has {}", data.len()));
    }
    Ok(data
        .chunks_exact(32)
        .map(|c| {
            let f = |k: usize| f64::from_le_bytes(c[8 * k..8 * k + 8].try_into().expect("8 bytes"));
            [f(0), f(1), f(2), f(3)]
        })
        .collect())
}

/// The raw text of `key`'s value in a Python dict literal (values: quoted string, bool, tuple).
fn value_of<'a>(dict: &'a str, key: &str) -> std::result::Result<&'a str, String> {
    for quote in ['\'', '"'] {
        let pat = format!("{quote}{key}{quote}");
        if let Some(pos) = dict.find(&pat) {
            let rest = dict[pos + pat.len()..].trim_start();
            let rest =
                rest.strip_prefix(':').ok_or_else(|| format!("bad .npy header: no ':' after {key}"))?.trim_start();
            let end = if rest.starts_with('(') {
                rest.find(')').map(|i| i + 1)
            } else if let Some(q) = rest.chars().next().filter(|c| *c == '\'' || *c == '"') {
                rest[1..].find(q).map(|i| i + 2)
            } else {
                Some(rest.find(',').unwrap_or(rest.len()))
            };
            let end = end.ok_or_else(|| format!("bad .npy header value of {key}"))?;
            return Ok(rest[..end].trim());
        }
    }
    Err(format!(".npy header has no '{key}'"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_aligned_and_numpy_shaped() {
        for rows in [0, 1, 7, 123_456] {
            let h = header(rows);
            assert_eq!(h.len() % 64, 0);
            assert_eq!(*h.last().unwrap(), b'\n');
            let text = std::str::from_utf8(&h[10..]).unwrap();
            assert!(text.starts_with(&format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, 4), }}")));
        }
    }

    #[test]
    fn parses_numpy_written_header_variants() {
        let rows = [[1.0, -2.5, 3e-300, f64::MAX]];
        let mut bytes = to_bytes(&rows);
        assert_eq!(parse(&bytes).unwrap(), rows);
        // numpy >= 2 may write keys in another order and without trailing ", ".
        let dict = "{'shape': (1, 4), 'fortran_order': False, 'descr': '<f8'}";
        let mut h = b"\x93NUMPY\x01\x00".to_vec();
        let body = format!("{dict:<117}\n");
        h.extend_from_slice(&(body.len() as u16).to_le_bytes());
        h.extend_from_slice(body.as_bytes());
        let data = bytes.split_off(bytes.len() - 32);
        h.extend_from_slice(&data);
        assert_eq!(parse(&h).unwrap(), rows);
    }
}
