//! Versioned binary files for parameters and optimizer state.
//!
//! Container (all integers little-endian):
//!
//! ```text
//! magic     8 bytes     identifies the kind of file ("RL2-NN\r\n" for parameter files)
//! version   u32         format version of that kind (this build writes and reads 1)
//! body      …           the sections of that kind
//! checksum  u64         FNV-1a 64 of every byte before it (detects truncation, bit rot)
//! ```
//!
//! Within a body: `u32`/`u64`/`f64` fixed width, strings as `u32` length + UTF-8,
//! f32 arrays as raw little-endian words (bit-exact round trip). A parameter file holds
//! the [`ParamStore`] (name, shape and values of each tensor) and then the optimizers
//! (Adam constants, step count, parameter ids, first and second moments).
//! Files are written atomically: `path.tmp`, then a rename.

use std::fmt;
use std::path::{Path, PathBuf};

use super::adam::{Adam, AdamConfig};
use super::matrix::Matrix;
use super::params::{ParamId, ParamStore};

/// Magic of a parameter file.
pub const PARAMS_MAGIC: &[u8; 8] = b"RL2-NN\r\n";
/// Version of the parameter file format written by this build.
pub const PARAMS_VERSION: u32 = 1;

/// An error of the `nn` module: reading or writing a file.
#[derive(Debug)]
pub enum NnError {
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The file does not start with the expected magic bytes.
    NotThisFormat { path: PathBuf, expected: String },
    UnsupportedVersion {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    /// Truncated, checksum mismatch or inconsistent contents.
    Corrupt { path: PathBuf, detail: String },
}

impl fmt::Display for NnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NnError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            NnError::NotThisFormat { path, expected } => {
                write!(f, "{}: not {expected} (wrong magic bytes at the start of the file)", path.display())
            }
            NnError::UnsupportedVersion { path, found, supported } => write!(
                f,
                "{}: format version {found}, this build reads version {supported}; re-create the file with this build",
                path.display()
            ),
            NnError::Corrupt { path, detail } => write!(f, "{}: corrupt file: {detail}", path.display()),
        }
    }
}

impl std::error::Error for NnError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            NnError::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// FNV-1a, 64 bits: a file's checksum here, a cache fingerprint and a day's noise seed
/// in [`crate::paper::demonstrations`].
pub(crate) fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Builds the bytes of a file: magic and version first, checksum on [`BinWriter::finish`].
pub struct BinWriter {
    buf: Vec<u8>,
}

impl BinWriter {
    pub fn new(magic: &[u8; 8], version: u32) -> Self {
        let mut w = BinWriter { buf: Vec::new() };
        w.buf.extend_from_slice(magic);
        w.u32(version);
        w
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn str(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.buf.extend_from_slice(s.as_bytes());
    }
    pub fn f32s(&mut self, xs: &[f32]) {
        self.buf.reserve(xs.len() * 4);
        for x in xs {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }
    /// A matrix: rows, cols, values.
    pub fn matrix(&mut self, m: &Matrix) {
        self.u32(m.rows() as u32);
        self.u32(m.cols() as u32);
        self.f32s(m.as_slice());
    }

    /// Append the checksum and return the file's bytes.
    pub fn finish(mut self) -> Vec<u8> {
        let h = fnv1a(&self.buf);
        self.u64(h);
        self.buf
    }
}

/// Reads a file written by [`BinWriter`]; every error names the file and what was read.
pub struct BinReader {
    path: PathBuf,
    buf: Vec<u8>,
    pos: usize,
    end: usize,
}

impl BinReader {
    /// Read `path`, check magic (`what` names the kind in errors), checksum and that the
    /// version is `supported`.
    pub fn open(path: &Path, magic: &[u8; 8], what: &str, supported: u32) -> Result<Self, NnError> {
        let buf = std::fs::read(path).map_err(|source| NnError::Io {
            path: path.into(),
            source,
        })?;
        Self::from_bytes(path, buf, magic, what, supported)
    }

    pub fn from_bytes(
        path: &Path,
        buf: Vec<u8>,
        magic: &[u8; 8],
        what: &str,
        supported: u32,
    ) -> Result<Self, NnError> {
        if buf.len() < 8 || &buf[..8] != magic {
            return Err(NnError::NotThisFormat {
                path: path.into(),
                expected: what.into(),
            });
        }
        let mut r = BinReader {
            path: path.into(),
            end: buf.len(),
            buf,
            pos: 8,
        };
        let found = r.u32("format version")?;
        if found != supported {
            return Err(NnError::UnsupportedVersion {
                path: path.into(),
                found,
                supported,
            });
        }
        if r.buf.len() < 20 {
            return Err(r.corrupt("file ends before its checksum (truncated)".into()));
        }
        let body_end = r.buf.len() - 8;
        let stored = u64::from_le_bytes(r.buf[body_end..].try_into().unwrap_or([0; 8]));
        if fnv1a(&r.buf[..body_end]) != stored {
            return Err(r.corrupt("checksum mismatch (truncated or modified)".into()));
        }
        r.end = body_end;
        Ok(r)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// An error naming this file.
    pub fn corrupt(&self, detail: String) -> NnError {
        NnError::Corrupt {
            path: self.path.clone(),
            detail,
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], NnError> {
        if self.end - self.pos < n {
            return Err(self.corrupt(format!("ends at byte {} while reading {what}", self.pos)));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    pub fn u8(&mut self, what: &str) -> Result<u8, NnError> {
        Ok(self.take(1, what)?[0])
    }
    pub fn u32(&mut self, what: &str) -> Result<u32, NnError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    pub fn u64(&mut self, what: &str) -> Result<u64, NnError> {
        let mut a = [0; 8];
        a.copy_from_slice(self.take(8, what)?);
        Ok(u64::from_le_bytes(a))
    }
    pub fn f64(&mut self, what: &str) -> Result<f64, NnError> {
        Ok(f64::from_bits(self.u64(what)?))
    }
    pub fn str(&mut self, what: &str) -> Result<String, NnError> {
        let n = self.u32(what)? as usize;
        let b = self.take(n, what)?.to_vec();
        String::from_utf8(b).map_err(|_| self.corrupt(format!("{what} is not UTF-8")))
    }
    pub fn f32s(&mut self, n: usize, what: &str) -> Result<Vec<f32>, NnError> {
        let nbytes = n
            .checked_mul(4)
            .ok_or_else(|| self.corrupt(format!("{what}: absurd length {n}")))?;
        let b = self.take(nbytes, what)?;
        Ok(b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
    pub fn matrix(&mut self, what: &str) -> Result<Matrix, NnError> {
        let r = self.u32(what)? as usize;
        let c = self.u32(what)? as usize;
        let n = r
            .checked_mul(c)
            .ok_or_else(|| self.corrupt(format!("{what}: absurd shape {r}×{c}")))?;
        Ok(Matrix::from_vec(r, c, self.f32s(n, what)?))
    }

    /// Error unless every body byte was read.
    pub fn expect_end(&self) -> Result<(), NnError> {
        if self.pos != self.end {
            return Err(self.corrupt(format!(
                "{} unread bytes after the last section",
                self.end - self.pos
            )));
        }
        Ok(())
    }
}

impl ParamStore {
    /// Section: tensor count, then name and matrix of each.
    pub fn write_to(&self, w: &mut BinWriter) {
        w.u32(self.len() as u32);
        for id in self.ids() {
            w.str(self.name(id));
            w.matrix(self.value(id));
        }
    }

    pub fn read_from(r: &mut BinReader) -> Result<ParamStore, NnError> {
        let n = r.u32("parameter count")?;
        let mut store = ParamStore::new();
        for k in 0..n {
            let name = r.str(&format!("name of parameter {k}"))?;
            let m = r.matrix(&format!("parameter {name}"))?;
            store.add(name, m);
        }
        Ok(store)
    }
}

impl Adam {
    /// Section: constants, step count, then each parameter id with its two moments.
    pub fn write_to(&self, w: &mut BinWriter) {
        w.f64(self.config.beta1);
        w.f64(self.config.beta2);
        w.f64(self.config.eps);
        w.u64(self.t);
        w.u32(self.params.len() as u32);
        for (k, p) in self.params.iter().enumerate() {
            w.u32(p.0 as u32);
            w.f32s(self.m[k].as_slice());
            w.f32s(self.v[k].as_slice());
        }
    }

    /// Read an optimizer whose parameters live in `store` (shapes are taken from it).
    pub fn read_from(r: &mut BinReader, store: &ParamStore) -> Result<Adam, NnError> {
        let config = AdamConfig {
            beta1: r.f64("Adam β1")?,
            beta2: r.f64("Adam β2")?,
            eps: r.f64("Adam ε")?,
        };
        let t = r.u64("Adam step count")?;
        let n = r.u32("Adam parameter count")? as usize;
        let (mut params, mut m, mut v) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..n {
            let id = r.u32("Adam parameter id")? as usize;
            if id >= store.len() {
                return Err(r.corrupt(format!(
                    "Adam refers to parameter {id}, the file has {}",
                    store.len()
                )));
            }
            let (rows, cols) = store.value(ParamId(id)).shape();
            let what = format!("Adam moments of {}", store.name(ParamId(id)));
            m.push(Matrix::from_vec(rows, cols, r.f32s(rows * cols, &what)?));
            v.push(Matrix::from_vec(rows, cols, r.f32s(rows * cols, &what)?));
            params.push(ParamId(id));
        }
        Ok(Adam {
            config,
            params,
            m,
            v,
            t,
        })
    }
}

/// Save parameters and optimizers to a parameter file.
pub fn save_params(path: &Path, store: &ParamStore, optimizers: &[&Adam]) -> Result<(), NnError> {
    let mut w = BinWriter::new(PARAMS_MAGIC, PARAMS_VERSION);
    store.write_to(&mut w);
    w.u32(optimizers.len() as u32);
    for o in optimizers {
        o.write_to(&mut w);
    }
    crate::atomic::write_file(path, &w.finish()).map_err(|source| NnError::Io {
        path: path.into(),
        source,
    })
}

/// Load a parameter file written by [`save_params`].
pub fn load_params(path: &Path) -> Result<(ParamStore, Vec<Adam>), NnError> {
    let mut r = BinReader::open(path, PARAMS_MAGIC, "an rl2 parameter file", PARAMS_VERSION)?;
    let store = ParamStore::read_from(&mut r)?;
    let n = r.u32("optimizer count")?;
    let opts = (0..n)
        .map(|_| Adam::read_from(&mut r, &store))
        .collect::<Result<Vec<_>, _>>()?;
    r.expect_end()?;
    Ok((store, opts))
}
