//! The one binary container behind the project's single-file formats (`.lfz`
//! and `.vlf`; docs/FORMAT.md): 8 magic bytes, the header's length (u64 LE)
//! and CRC-32 (u32 LE), the header as JSON, then the sections it describes,
//! each with its offset from the end of the header, stored size, decoded
//! size, CRC-32 of the stored bytes and codec.
//!
//! Reading checks, in order and before anything is used or allocated: the
//! file is a regular file; the magic; the header's length against
//! [`MAX_HEADER`] and the file; its checksum; and, per section, its bounds
//! within the file, its checksum, its codec and its decoded size against what
//! the caller expects. Writing refuses a header holding `null` (what
//! `serde_json` makes of NaN and ∞), so a file is never written that could
//! not be read back.

use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fsio::Output;
use crate::CoreError;

/// Largest accepted header, bytes.
pub const MAX_HEADER: u64 = 64 << 20;
/// Bytes before the header: magic, length, CRC-32.
pub const PREAMBLE: u64 = 20;

/// How a section's bytes are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Codec {
    /// As they are.
    Raw,
    /// One zstd frame.
    Zstd,
}

/// Where one section lies and how to decode it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Section {
    /// Offset from the end of the header, bytes.
    pub offset: u64,
    /// Stored size, bytes.
    pub bytes: u64,
    /// Size once decoded, bytes.
    pub raw_bytes: u64,
    /// CRC-32 (IEEE) of the stored bytes.
    pub crc32: u32,
    /// How the bytes are stored.
    pub codec: Codec,
}

/// A container format: its magic bytes and its name for messages.
#[derive(Debug, Clone, Copy)]
pub struct Format {
    /// The first 8 bytes of every file.
    pub magic: &'static [u8; 8],
    /// What the file is, for messages ("compressed light field (.lfz)").
    pub what: &'static str,
}

fn corrupt(path: &Path, message: impl Into<String>) -> CoreError {
    CoreError::Corrupt {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// The sections of a file being written, in order: each is added once its
/// stored bytes (or their length and CRC, for data streamed at write time)
/// are known.
#[derive(Default)]
pub struct SectionsBuilder<'a> {
    end: u64,
    parts: Vec<Part<'a>>,
}

/// Writes a streamed section's bytes when the file is written.
type StreamFn<'a> = Box<dyn Fn(&mut dyn Write) -> std::io::Result<()> + 'a>;

enum Part<'a> {
    Bytes(Vec<u8>),
    Stream(StreamFn<'a>),
}

impl<'a> SectionsBuilder<'a> {
    /// A builder with no sections.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `raw`, stored with `codec` (zstd at `level`).
    pub fn add(&mut self, raw: &[u8], codec: Codec, level: i32) -> Result<Section, CoreError> {
        let stored = match codec {
            Codec::Raw => raw.to_vec(),
            Codec::Zstd => zstd::bulk::compress(raw, level).map_err(|e| CoreError::Write {
                path: PathBuf::from("(in memory)"),
                message: format!("zstd: {e}"),
            })?,
        };
        let s = Section {
            offset: self.end,
            bytes: stored.len() as u64,
            raw_bytes: raw.len() as u64,
            crc32: crc32fast::hash(&stored),
            codec,
        };
        self.end += s.bytes;
        self.parts.push(Part::Bytes(stored));
        Ok(s)
    }

    /// Adds bytes already stored with `codec` (compressed by the caller,
    /// for example in parallel), which decode to `raw_bytes` bytes.
    pub fn add_stored(&mut self, stored: Vec<u8>, raw_bytes: u64, codec: Codec) -> Section {
        let s = Section {
            offset: self.end,
            bytes: stored.len() as u64,
            raw_bytes,
            crc32: crc32fast::hash(&stored),
            codec,
        };
        self.end += s.bytes;
        self.parts.push(Part::Bytes(stored));
        s
    }

    /// Adds a raw section of `bytes` bytes with CRC-32 `crc32`, which
    /// `write` produces when the file is written (for data too large to copy).
    pub fn add_streamed(
        &mut self,
        bytes: u64,
        crc32: u32,
        write: impl Fn(&mut dyn Write) -> std::io::Result<()> + 'a,
    ) -> Section {
        let s = Section {
            offset: self.end,
            bytes,
            raw_bytes: bytes,
            crc32,
            codec: Codec::Raw,
        };
        self.end += bytes;
        self.parts.push(Part::Stream(Box::new(write)));
        s
    }

    /// Writes the file: preamble, `header`, the sections. Atomic (see
    /// [`crate::fsio::write_atomic`]). Returns the file's size.
    pub fn write<H: Serialize>(self, out: &Output, format: &Format, header: &H) -> Result<u64, CoreError> {
        let json = header_bytes(header).map_err(|m| CoreError::Write {
            path: out.path().to_path_buf(),
            message: m,
        })?;
        let total = PREAMBLE + json.len() as u64 + self.end;
        crate::fsio::write_atomic(out, |w| self.emit(w, format, &json).map_err(|e| e.to_string()))?;
        Ok(total)
    }

    /// The whole file in memory (for files small enough to hold twice).
    pub fn to_bytes<H: Serialize>(self, format: &Format, header: &H) -> Result<Vec<u8>, CoreError> {
        let json = header_bytes(header).map_err(|m| CoreError::Write {
            path: PathBuf::from("(in memory)"),
            message: m,
        })?;
        let mut bytes = Vec::with_capacity((PREAMBLE + json.len() as u64 + self.end) as usize);
        self.emit(&mut bytes, format, &json)
            .expect("writing to memory does not fail");
        Ok(bytes)
    }

    fn emit(&self, w: &mut dyn Write, format: &Format, json: &[u8]) -> std::io::Result<()> {
        w.write_all(format.magic)?;
        w.write_all(&(json.len() as u64).to_le_bytes())?;
        w.write_all(&crc32fast::hash(json).to_le_bytes())?;
        w.write_all(json)?;
        for p in &self.parts {
            match p {
                Part::Bytes(b) => w.write_all(b)?,
                Part::Stream(f) => f(w)?,
            }
        }
        Ok(())
    }
}

/// The header as JSON, refusing `null` anywhere (a non-finite number).
fn header_bytes<H: Serialize>(header: &H) -> Result<Vec<u8>, String> {
    let value = serde_json::to_value(header).map_err(|e| e.to_string())?;
    if let Some(at) = find_null(&value, String::new()) {
        return Err(format!(
            "the header field `{at}` is not a finite number; nothing was written"
        ));
    }
    Ok(serde_json::to_vec_pretty(&value).expect("a JSON value serialises"))
}

fn find_null(v: &serde_json::Value, at: String) -> Option<String> {
    match v {
        serde_json::Value::Null => Some(if at.is_empty() { ".".into() } else { at }),
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, x)| find_null(x, format!("{at}[{i}]"))),
        serde_json::Value::Object(o) => o
            .iter()
            .find_map(|(k, x)| find_null(x, if at.is_empty() { k.clone() } else { format!("{at}.{k}") })),
        _ => None,
    }
}

/// An opened container: its checked header and the way to its sections.
pub struct Reader {
    path: PathBuf,
    file: BufReader<std::fs::File>,
    data_start: u64,
    data_len: u64,
    /// The header's JSON, checked against its CRC.
    pub header: Vec<u8>,
}

impl std::fmt::Debug for Reader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reader")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

/// Whether `head` (the four bytes where the header checksum is now) and
/// `header` (the `len` bytes after them) begin a format-version-1 header:
/// JSON of `len` bytes that started right after the length, with
/// `"version": 1`.
fn is_version_1_header(head: &[u8], header: &[u8]) -> bool {
    if head.first() != Some(&b'{') {
        return false;
    }
    let keep = header.len().saturating_sub(head.len());
    let json: Vec<u8> = head.iter().chain(&header[..keep]).copied().collect();
    serde_json::from_slice::<serde_json::Value>(&json)
        .ok()
        .and_then(|v| v.get("version").and_then(|v| v.as_u64()))
        == Some(1)
}

impl Reader {
    /// Opens `path` as a file of `format`: checks the magic, the header's
    /// length and checksum. The header is not yet interpreted.
    pub fn open(path: &Path, format: &Format) -> Result<Reader, CoreError> {
        let f = crate::fsio::open_input(path, format.what)?;
        let file_len = f.metadata().map(|m| m.len()).unwrap_or(0);
        let mut file = BufReader::with_capacity(1 << 20, f);
        let mut pre = [0u8; PREAMBLE as usize];
        let got = read_up_to(&mut file, &mut pre).map_err(|e| corrupt(path, crate::fsio::io_text(&e)))?;
        if got < 8 || &pre[..8] != format.magic {
            return Err(corrupt(
                path,
                format!("not a {}: the magic bytes are missing", format.what),
            ));
        }
        if got < pre.len() {
            return Err(corrupt(path, "truncated in the preamble"));
        }
        let len = u64::from_le_bytes(pre[8..16].try_into().expect("8 bytes"));
        let crc = u32::from_le_bytes(pre[16..20].try_into().expect("4 bytes"));
        if len > MAX_HEADER {
            return Err(corrupt(
                path,
                format!("header length {len} is larger than any valid header"),
            ));
        }
        if PREAMBLE + len > file_len {
            return Err(corrupt(path, "truncated: the header runs past the end of the file"));
        }
        let mut header = vec![0u8; len as usize];
        file.read_exact(&mut header)
            .map_err(|_| corrupt(path, "truncated in the header"))?;
        if crc32fast::hash(&header) != crc {
            // Format version 1 had no header checksum: its JSON began where
            // the checksum is now. Only a header that reads as version 1's
            // JSON is called one (a checksum may begin with `{` by chance).
            if is_version_1_header(&pre[16..], &header) {
                return Err(corrupt(
                    path,
                    format!(
                        "a {} of format version 1, written by an earlier version of this program; re-create it",
                        format.what
                    ),
                ));
            }
            return Err(corrupt(path, "the header fails its checksum: the file is corrupted"));
        }
        Ok(Reader {
            path: path.to_path_buf(),
            file,
            data_start: PREAMBLE + len,
            data_len: file_len - PREAMBLE - len,
            header,
        })
    }

    /// The header parsed as `H`; errors name the field at fault.
    pub fn parse<H: for<'de> Deserialize<'de>>(&self) -> Result<H, CoreError> {
        let de = &mut serde_json::Deserializer::from_slice(&self.header);
        serde_path_to_error::deserialize(de).map_err(|e| {
            let at = e.path().to_string();
            corrupt(&self.path, format!("invalid header at `{at}`: {}", e.into_inner()))
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes after the header.
    pub fn data_len(&self) -> u64 {
        self.data_len
    }

    fn locate(&mut self, s: &Section, what: &str) -> Result<(), CoreError> {
        let end = s.offset.checked_add(s.bytes);
        if end.is_none_or(|e| e > self.data_len) {
            return Err(corrupt(
                &self.path,
                format!("truncated: the {what} runs past the end of the file"),
            ));
        }
        self.file
            .seek(SeekFrom::Start(self.data_start + s.offset))
            .map_err(|e| corrupt(&self.path, crate::fsio::io_text(&e)))?;
        Ok(())
    }

    /// Reads, checks and decodes a section that must decode to exactly
    /// `expect` bytes; `what` names it in errors.
    pub fn section(&mut self, s: &Section, expect: u64, what: &str) -> Result<Vec<u8>, CoreError> {
        if s.raw_bytes != expect {
            return Err(corrupt(
                &self.path,
                format!("the {what} should hold {expect} bytes, the header says {}", s.raw_bytes),
            ));
        }
        if s.codec == Codec::Raw && s.bytes != expect {
            return Err(corrupt(
                &self.path,
                format!("the {what} is stored raw in {} bytes, not {expect}", s.bytes),
            ));
        }
        self.locate(s, what)?;
        let mut stored = vec![0u8; s.bytes as usize];
        self.file
            .read_exact(&mut stored)
            .map_err(|_| corrupt(&self.path, format!("truncated in the {what}")))?;
        if crc32fast::hash(&stored) != s.crc32 {
            return Err(corrupt(
                &self.path,
                format!("the {what} fails its checksum: the file is corrupted"),
            ));
        }
        let raw = match s.codec {
            Codec::Raw => stored,
            Codec::Zstd => zstd::bulk::decompress(&stored, expect as usize)
                .map_err(|e| corrupt(&self.path, format!("the {what} does not decompress: {e}")))?,
        };
        if raw.len() as u64 != expect {
            return Err(corrupt(
                &self.path,
                format!("the {what} decompresses to {} bytes, not {expect}", raw.len()),
            ));
        }
        Ok(raw)
    }

    /// Checks a section's bounds and checksum without keeping it (for
    /// `info`): the data streams through the CRC.
    pub fn verify(&mut self, s: &Section, what: &str) -> Result<(), CoreError> {
        self.locate(s, what)?;
        let mut h = crc32fast::Hasher::new();
        let mut left = s.bytes;
        let mut buf = vec![0u8; 1 << 20];
        while left > 0 {
            let k = left.min(buf.len() as u64) as usize;
            self.file
                .read_exact(&mut buf[..k])
                .map_err(|_| corrupt(&self.path, format!("truncated in the {what}")))?;
            h.update(&buf[..k]);
            left -= k as u64;
        }
        if h.finalize() != s.crc32 {
            return Err(corrupt(
                &self.path,
                format!("the {what} fails its checksum: the file is corrupted"),
            ));
        }
        Ok(())
    }
}

fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// Whether `path` is a regular file starting with `format`'s magic.
pub fn is_format(path: &Path, format: &Format) -> bool {
    crate::fsio::starts_with_magic(path, &[format.magic])
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEST: Format = Format {
        magic: b"TST\0CT\r\n",
        what: "test container",
    };

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct H {
        x: f32,
        a: Section,
        b: Section,
    }

    fn write(dir: &Path, x: f32) -> Result<PathBuf, CoreError> {
        let p = dir.join("t.bin");
        let mut s = SectionsBuilder::new();
        let a = s.add(&[7u8; 1000], Codec::Zstd, 3)?;
        let b = s.add_streamed(4, crc32fast::hash(b"abcd"), |w| w.write_all(b"abcd"));
        s.write(&Output::new(&p, crate::fsio::PART)?, &TEST, &H { x, a, b })?;
        Ok(p)
    }

    #[test]
    fn round_trip_and_every_corruption_is_named() {
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), 1.5).unwrap();
        let mut r = Reader::open(&p, &TEST).unwrap();
        let h: H = r.parse().unwrap();
        assert_eq!(r.section(&h.a, 1000, "a").unwrap(), vec![7u8; 1000]);
        assert_eq!(r.section(&h.b, 4, "b").unwrap(), b"abcd");
        assert!(r
            .section(&h.b, 5, "b")
            .unwrap_err()
            .to_string()
            .contains("should hold 5"));
        let good = std::fs::read(&p).unwrap();
        let q = d.path().join("bad.bin");
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (b"nope".to_vec(), "magic"),
            (good[..12].to_vec(), "preamble"),
            (good[..40].to_vec(), "header runs past"),
            (
                {
                    let mut b = good.clone();
                    b[30] ^= 1;
                    b
                },
                "header fails its checksum",
            ),
            (good[..good.len() - 2].to_vec(), "truncated"),
            (
                {
                    let mut b = good.clone();
                    let n = b.len();
                    b[n - 1] ^= 1;
                    b
                },
                "b fails its checksum",
            ),
        ];
        for (bytes, want) in cases {
            std::fs::write(&q, &bytes).unwrap();
            let e = Reader::open(&q, &TEST).and_then(|mut r| {
                let h: H = r.parse()?;
                r.section(&h.a, 1000, "a")?;
                r.section(&h.b, 4, "b").map(|_| ())
            });
            let e = e.unwrap_err().to_string();
            assert!(e.contains(want), "{want}: {e}");
        }
    }

    #[test]
    fn only_a_version_1_layout_is_called_version_1() {
        let d = tempfile::tempdir().unwrap();
        let q = d.path().join("v.bin");
        let open = |bytes: &[u8]| {
            std::fs::write(&q, bytes).unwrap();
            Reader::open(&q, &TEST).err().map(|e| e.to_string()).unwrap_or_default()
        };
        // Version 1: magic, length, then the JSON (no checksum).
        let json = br#"{"version": 1, "x": 2}"#;
        let mut v1 = TEST.magic.to_vec();
        v1.extend_from_slice(&(json.len() as u64).to_le_bytes());
        v1.extend_from_slice(json);
        v1.extend_from_slice(&[0u8; 8]);
        assert!(open(&v1).contains("format version 1"), "{}", open(&v1));
        // A current file whose damaged header's checksum happens to begin
        // with `{` is a damaged file, not version 1 (1 file in 256 would be).
        let good = std::fs::read(write(d.path(), 1.5).unwrap()).unwrap();
        let mut b = good.clone();
        b[16] = b'{';
        let e = open(&b);
        assert!(e.contains("header fails its checksum"), "{e}");
    }

    #[test]
    fn a_non_finite_header_is_never_written() {
        let d = tempfile::tempdir().unwrap();
        let e = write(d.path(), f32::NAN).unwrap_err().to_string();
        assert!(e.contains("`x` is not a finite number"), "{e}");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
    }

    #[test]
    fn unknown_codecs_and_keys_are_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = write(d.path(), 1.0).unwrap();
        let mut bytes = std::fs::read(&p).unwrap();
        let len = u64::from_le_bytes(bytes[8..16].try_into().unwrap()) as usize;
        let text = String::from_utf8(bytes[20..20 + len].to_vec()).unwrap();
        for (from, to, want) in [
            ("\"zstd\"", "\"lz4\"", "unknown variant"),
            ("\"x\"", "\"y\"", "unknown field"),
        ] {
            let t = text.replacen(from, to, 1);
            let mut b = bytes[..8].to_vec();
            b.extend((t.len() as u64).to_le_bytes());
            b.extend(crc32fast::hash(t.as_bytes()).to_le_bytes());
            b.extend(t.as_bytes());
            b.extend(&bytes[20 + len..]);
            std::fs::write(&p, &b).unwrap();
            let e = Reader::open(&p, &TEST).unwrap().parse::<H>().err().unwrap().to_string();
            assert!(e.contains(want), "{e}");
        }
        bytes.truncate(8);
        std::fs::write(&p, &bytes).unwrap();
        assert!(is_format(&p, &TEST));
    }
}
