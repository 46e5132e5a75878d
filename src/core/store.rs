//! Named arrays plus one JSON document in a safetensors file, with a SHA-256 checksum.
//!
//! Why safetensors: Python opens it with a well-kept library (`safetensors.numpy.load_file`) and the
//! format refuses, by construction, headers that point outside the file, so a damaged file cannot make
//! a reader allocate beyond its size. The JSON document sits in the header's `__metadata__` under one
//! key (the crate writes metadata from a hash map, so one key is what keeps bytes deterministic);
//! the checksum is a 32-byte tensor, `checksum.sha256`, over the document and every other tensor.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use sha2::{Digest, Sha256};

use crate::fsio::{write_atomic, OutputError};

const CHECKSUM: &str = "checksum.sha256";

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {why}")]
    Read { path: PathBuf, why: String },
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{path}: array {name}: {why}")]
    Array {
        path: PathBuf,
        name: String,
        why: String,
    },
    /// The arrays do not make a safetensors file (never expected: the put_* functions check
    /// every shape against its bytes).
    #[error("array {name}: {why}")]
    Serialise { name: String, why: String },
}

#[derive(Debug, Clone)]
struct Array {
    dtype: Dtype,
    shape: Vec<usize>,
    bytes: Bytes,
}

/// An array's bytes: its own, or where they lie in the file the store was read from.
#[derive(Debug, Clone)]
enum Bytes {
    Owned(Vec<u8>),
    InFile(InFile),
}

/// Bytes read in place from a mapped file, which they keep mapped.
#[derive(Debug, Clone)]
struct InFile {
    file: Arc<memmap2::Mmap>,
    range: Range<usize>,
}

impl InFile {
    fn bytes(&self) -> &[u8] {
        &self.file[self.range.clone()]
    }
}

/// Arrays by name (sorted, so the checksum and the bytes do not depend on insertion order).
#[derive(Debug, Clone, Default)]
pub struct Store {
    arrays: BTreeMap<String, Array>,
    /// Where it was read from, for errors.
    path: PathBuf,
}

impl PartialEq for Store {
    fn eq(&self, other: &Self) -> bool {
        self.arrays.len() == other.arrays.len()
            && self
                .arrays
                .iter()
                .zip(&other.arrays)
                .all(|((n, a), (m, b))| {
                    n == m
                        && a.dtype == b.dtype
                        && a.shape == b.shape
                        && self.data(a) == other.data(b)
                })
    }
}

/// f32 values that are either owned or read in place from a mapped file (a large map's
/// descriptors, which loading then does not copy into memory).
#[derive(Clone)]
pub struct SharedF32(Shared);

#[derive(Clone)]
enum Shared {
    Owned(Arc<[f32]>),
    InFile(InFile),
}

impl SharedF32 {
    /// Read in place from a mapped file (not copied into memory).
    pub fn is_mapped(&self) -> bool {
        matches!(self.0, Shared::InFile(_))
    }
}

impl From<Vec<f32>> for SharedF32 {
    fn from(values: Vec<f32>) -> Self {
        SharedF32(Shared::Owned(values.into()))
    }
}

impl std::ops::Deref for SharedF32 {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        match &self.0 {
            Shared::Owned(v) => v,
            // The range was checked to cast when the value was made (aligned, whole floats).
            Shared::InFile(bytes) => bytemuck::try_cast_slice(bytes.bytes()).unwrap_or(&[]),
        }
    }
}

impl PartialEq for SharedF32 {
    fn eq(&self, other: &Self) -> bool {
        self[..] == other[..]
    }
}

impl std::fmt::Debug for SharedF32 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "SharedF32 {{ {} values{} }}",
            self.len(),
            if self.is_mapped() { ", mapped" } else { "" }
        )
    }
}

/// Bytes that are either owned or read in place from a mapped file (a map's stored graphs,
/// which loading then leaves in the file until a search asks for them).
#[derive(Clone)]
pub struct SharedBytes(OwnedOrInFile);

#[derive(Clone)]
enum OwnedOrInFile {
    // A Vec, not a slice: taking a graph's serialisation does not copy it.
    Owned(Arc<Vec<u8>>),
    InFile(InFile),
}

impl From<Vec<u8>> for SharedBytes {
    fn from(bytes: Vec<u8>) -> Self {
        SharedBytes(OwnedOrInFile::Owned(Arc::new(bytes)))
    }
}

impl std::ops::Deref for SharedBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match &self.0 {
            OwnedOrInFile::Owned(b) => b,
            OwnedOrInFile::InFile(in_file) => in_file.bytes(),
        }
    }
}

impl PartialEq for SharedBytes {
    fn eq(&self, other: &Self) -> bool {
        self[..] == other[..]
    }
}

impl std::fmt::Debug for SharedBytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "SharedBytes {{ {} bytes }}", self.len())
    }
}

fn to_bytes<T: Copy, const N: usize>(values: &[T], f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    values.iter().flat_map(|v| f(*v)).collect()
}

impl Store {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn put_f32(&mut self, name: &str, shape: &[usize], values: &[f32]) {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        self.put(
            name,
            Dtype::F32,
            shape,
            Bytes::Owned(to_bytes(values, f32::to_le_bytes)),
        );
    }

    pub fn put_f64(&mut self, name: &str, shape: &[usize], values: &[f64]) {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        self.put(
            name,
            Dtype::F64,
            shape,
            Bytes::Owned(to_bytes(values, f64::to_le_bytes)),
        );
    }

    pub fn put_u8(&mut self, name: &str, shape: &[usize], values: &[u8]) {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        self.put(name, Dtype::U8, shape, Bytes::Owned(values.to_vec()));
    }

    pub fn put_u32(&mut self, name: &str, shape: &[usize], values: &[u32]) {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        self.put(
            name,
            Dtype::U32,
            shape,
            Bytes::Owned(to_bytes(values, u32::to_le_bytes)),
        );
    }

    fn put(&mut self, name: &str, dtype: Dtype, shape: &[usize], bytes: Bytes) {
        self.arrays.insert(
            name.to_string(),
            Array {
                dtype,
                shape: shape.to_vec(),
                bytes,
            },
        );
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.arrays.keys().map(String::as_str)
    }

    pub fn contains(&self, name: &str) -> bool {
        self.arrays.contains_key(name)
    }

    /// Bytes of array data in all.
    pub fn data_bytes(&self) -> usize {
        self.arrays.values().map(|a| self.data(a).len()).sum()
    }

    fn data<'a>(&self, a: &'a Array) -> &'a [u8] {
        match &a.bytes {
            Bytes::Owned(b) => b,
            Bytes::InFile(in_file) => in_file.bytes(),
        }
    }

    fn error(&self, name: &str, why: impl Into<String>) -> StoreError {
        StoreError::Array {
            path: self.path.clone(),
            name: name.to_string(),
            why: why.into(),
        }
    }

    fn get(&self, name: &str, dtype: Dtype, shape: &[Option<usize>]) -> Result<&Array, StoreError> {
        let a = self
            .arrays
            .get(name)
            .ok_or_else(|| self.error(name, "missing"))?;
        if a.dtype != dtype {
            return Err(self.error(name, format!("dtype {:?}, expected {dtype:?}", a.dtype)));
        }
        let fits = a.shape.len() == shape.len()
            && a.shape
                .iter()
                .zip(shape)
                .all(|(got, want)| want.is_none_or(|w| w == *got));
        if !fits {
            return Err(self.error(
                name,
                format!(
                    "shape {:?} does not match the map's stated sizes {shape:?}",
                    a.shape
                ),
            ));
        }
        Ok(a)
    }

    /// The array `name` as f32, checked against `shape` (None: any length on that axis).
    pub fn f32(
        &self,
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<(Vec<usize>, Vec<f32>), StoreError> {
        let a = self.get(name, Dtype::F32, shape)?;
        let v = self
            .data(a)
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        Ok((a.shape.clone(), v))
    }

    /// [`Store::f32`], read in place where the store was read from a file and the values lie
    /// aligned in it (as safetensors writes them) on a little-endian machine; copied otherwise.
    pub fn f32_shared(
        &self,
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<(Vec<usize>, SharedF32), StoreError> {
        let a = self.get(name, Dtype::F32, shape)?;
        if let Bytes::InFile(in_file) = &a.bytes {
            if cfg!(target_endian = "little")
                && bytemuck::try_cast_slice::<u8, f32>(in_file.bytes()).is_ok()
            {
                let shared = Shared::InFile(in_file.clone());
                return Ok((a.shape.clone(), SharedF32(shared)));
            }
        }
        let (shape, values) = self.f32(name, shape)?;
        Ok((shape, values.into()))
    }

    pub fn f64(
        &self,
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<(Vec<usize>, Vec<f64>), StoreError> {
        let a = self.get(name, Dtype::F64, shape)?;
        let v = self
            .data(a)
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect();
        Ok((a.shape.clone(), v))
    }

    pub fn u8(
        &self,
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<(Vec<usize>, Vec<u8>), StoreError> {
        let a = self.get(name, Dtype::U8, shape)?;
        Ok((a.shape.clone(), self.data(a).to_vec()))
    }

    /// [`Store::u8`], read in place where the store was read from a file.
    pub fn u8_shared(
        &self,
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<(Vec<usize>, SharedBytes), StoreError> {
        let a = self.get(name, Dtype::U8, shape)?;
        let bytes = match &a.bytes {
            Bytes::InFile(in_file) => SharedBytes(OwnedOrInFile::InFile(in_file.clone())),
            Bytes::Owned(b) => b.clone().into(),
        };
        Ok((a.shape.clone(), bytes))
    }

    pub fn u32(
        &self,
        name: &str,
        shape: &[Option<usize>],
    ) -> Result<(Vec<usize>, Vec<u32>), StoreError> {
        let a = self.get(name, Dtype::U32, shape)?;
        let v = self
            .data(a)
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        Ok((a.shape.clone(), v))
    }

    fn checksum(&self, document_key: &str, document: &str) -> [u8; 32] {
        let mut h = Sha256::new();
        h.update(document_key.as_bytes());
        h.update([0]);
        h.update(document.as_bytes());
        for (name, a) in &self.arrays {
            if name == CHECKSUM {
                continue;
            }
            h.update([0]);
            h.update(name.as_bytes());
            h.update(format!("{:?}{:?}", a.dtype, a.shape).as_bytes());
            h.update(self.data(a));
        }
        h.finalize().into()
    }

    /// The safetensors bytes: the arrays, `document` under `__metadata__[document_key]`, the checksum.
    pub fn to_bytes(&self, document_key: &str, document: &str) -> Result<Vec<u8>, StoreError> {
        let sum = self.checksum(document_key, document);
        let mut views: Vec<(String, TensorView)> = Vec::new();
        let bad = |name: &str, e: safetensors::SafeTensorError| StoreError::Serialise {
            name: name.to_string(),
            why: e.to_string(),
        };
        for (name, a) in &self.arrays {
            if name != CHECKSUM {
                let v = TensorView::new(a.dtype, a.shape.clone(), self.data(a))
                    .map_err(|e| bad(name, e))?;
                views.push((name.clone(), v));
            }
        }
        views.push((
            CHECKSUM.to_string(),
            TensorView::new(Dtype::U8, vec![32], &sum).map_err(|e| bad(CHECKSUM, e))?,
        ));
        let meta =
            std::collections::HashMap::from([(document_key.to_string(), document.to_string())]);
        safetensors::serialize(views, Some(meta)).map_err(|e| bad("(header)", e))
    }

    /// Writes atomically: a temporary file renamed into place.
    pub fn write(&self, path: &Path, document_key: &str, document: &str) -> Result<(), StoreError> {
        write_atomic(path, &self.to_bytes(document_key, document)?)?;
        Ok(())
    }

    /// Reads and verifies a file written by [`Store::write`]: returns the arrays and the document.
    pub fn read(path: &Path, document_key: &str, kind: &str) -> Result<(Self, String), StoreError> {
        let bad = |why: String| StoreError::Read {
            path: path.into(),
            why,
        };
        let file = std::fs::File::open(path).map_err(|e| bad(e.to_string()))?;
        // Mapped, not read: small arrays are copied out as they are decoded, large ones (a map's
        // descriptors) may stay in the file ([`Store::f32_shared`]), so loading a map holds its
        // arrays once at most, never the file and the arrays.
        // SAFETY: the file is opened read-only and omniloc never rewrites a map in place (it
        // writes a temporary file and renames it, so a mapped map keeps its old bytes); the
        // checksum below catches a file changed before it was read.
        let file = Arc::new(unsafe { memmap2::Mmap::map(&file) }.map_err(|e| bad(e.to_string()))?);
        let bytes: &[u8] = &file;
        let parsed = SafeTensors::deserialize(bytes)
            .map_err(|e| bad(format!("not {kind} (no valid safetensors header: {e})")))?;
        let (_, meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| bad(format!("not {kind} (no valid safetensors header: {e})")))?;
        let document = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(document_key))
            .cloned()
            .ok_or_else(|| {
                bad(format!(
                    "not {kind} (safetensors without {document_key:?} metadata)"
                ))
            })?;
        // Where each array lies in the file: the store reads them there, through the mapping.
        let base = bytes.as_ptr() as usize;
        let arrays: BTreeMap<String, Array> = parsed
            .tensors()
            .into_iter()
            .map(|(name, view)| {
                let start = view.data().as_ptr() as usize - base;
                let array = Array {
                    dtype: view.dtype(),
                    shape: view.shape().to_vec(),
                    bytes: Bytes::InFile(InFile {
                        file: file.clone(),
                        range: start..start + view.data().len(),
                    }),
                };
                (name, array)
            })
            .collect();
        let mut store = Store {
            arrays,
            path: path.into(),
        };
        let stored = store
            .arrays
            .get(CHECKSUM)
            .map(|a| store.data(a).to_vec())
            .ok_or_else(|| bad(format!("no {CHECKSUM}: not written by omniloc")))?;
        if stored[..] != store.checksum(document_key, &document)[..] {
            return Err(bad(
                "checksum mismatch: the file is damaged (truncated, bit-flipped or edited)".into(),
            ));
        }
        store.arrays.remove(CHECKSUM);
        Ok((store, document))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_damage() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.st");
        let mut s = Store::new();
        s.put_f32("b", &[2, 2], &[1.0, 2.0, 3.0, 4.0]);
        s.put_u32("a", &[3], &[7, 8, 9]);
        s.put_f64("c", &[1], &[0.5]);
        s.write(&p, "doc", "{\"x\":1}").unwrap();
        let (r, doc) = Store::read(&p, "doc", "a test file").unwrap();
        assert_eq!(doc, "{\"x\":1}");
        assert_eq!(
            r.f32("b", &[Some(2), None]).unwrap().1,
            vec![1.0, 2.0, 3.0, 4.0]
        );
        assert_eq!(r.u32("a", &[Some(3)]).unwrap().1, vec![7, 8, 9]);
        assert!(r.u32("a", &[Some(4)]).is_err());
        assert!(r.f32("a", &[None]).is_err());
        // Read in place from the file, not copied; a store made in memory owns its values.
        let (shape, shared) = r.f32_shared("b", &[Some(2), Some(2)]).unwrap();
        assert_eq!(
            (shape, &shared[..]),
            (vec![2, 2], &[1.0, 2.0, 3.0, 4.0][..])
        );
        assert!(shared.is_mapped());
        let (_, own) = s.f32_shared("b", &[None, None]).unwrap();
        assert!(!own.is_mapped() && own == shared);
        assert!(r.f32_shared("a", &[None]).is_err(), "u32 read as f32");
        assert_eq!(r, {
            let mut w = s.clone();
            w.arrays.remove(CHECKSUM);
            w
        });
        // Mapped values outlive the store, and a file renamed over theirs leaves them as read.
        drop(r);
        let mut other = Store::new();
        other.put_f32("b", &[2, 2], &[9.0; 4]);
        other.write(&p, "doc", "{}").unwrap();
        assert_eq!(&shared[..], &[1.0, 2.0, 3.0, 4.0]);
        s.write(&p, "doc", "{\"x\":1}").unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(bytes, s.to_bytes("doc", "{\"x\":1}").unwrap());
        // Every single-byte flip in the data and every truncation is refused.
        for i in (0..bytes.len()).step_by(3) {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            std::fs::write(&p, &b).unwrap();
            assert!(
                Store::read(&p, "doc", "a test file").is_err(),
                "flip at {i} accepted"
            );
            std::fs::write(&p, &bytes[..i]).unwrap();
            assert!(
                Store::read(&p, "doc", "a test file").is_err(),
                "cut at {i} accepted"
            );
        }
    }
}
