//! Motion-JPEG in AVI (RIFF, AVI 1.0 with an `idx1` index): every player
//! and ffmpeg open it, frames are independent JPEGs (any frame decodes on
//! its own, so seeking is one read and one decode), and a camera that gives
//! MJPEG is stored without re-encoding.
//!
//! The writer appends `00dc` chunks as frames come and patches sizes and
//! the index at the end. A file cut short by a crash has no index and wrong
//! sizes; the reader then walks the chunks and keeps every whole frame.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum AviError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not an MJPEG AVI: {reason}")]
    Format { path: PathBuf, reason: String },
    #[error("frame {index} is out of range (the video has {count} frames)")]
    NoFrame { index: usize, count: usize },
    #[error("the AVI is over 1 GiB; AVI 1.0 cannot hold more (split the run)")]
    TooLarge,
}

/// AVI 1.0 offsets are 32-bit; stop well before.
const MAX_FILE_BYTES: u64 = 1 << 30;
const AVIF_HASINDEX: u32 = 0x10;
const AVIIF_KEYFRAME: u32 = 0x10;

pub struct AviWriter {
    out: crate::run::disk::Appender,
    path: PathBuf,
    width: u32,
    height: u32,
    fps_num: u32,
    fps_den: u32,
    movi_start: u64,
    pos: u64,
    index: Vec<(u32, u32)>,
    max_frame: u32,
}

fn le32(v: u32) -> [u8; 4] {
    v.to_le_bytes()
}

impl AviWriter {
    /// `fps_num / fps_den` frames per second (e.g. 50/1, or 30000/1001).
    pub fn create(
        path: &Path,
        width: u32,
        height: u32,
        fps_num: u32,
        fps_den: u32,
    ) -> Result<Self, AviError> {
        Self::create_with(
            path,
            width,
            height,
            fps_num,
            fps_den,
            &crate::run::disk::file_opener(),
        )
    }

    /// As [`AviWriter::create`], the file opened by `open`. A frame is a
    /// whole record: a failed write leaves the file at its last whole
    /// frame, which the reader's scan recovers.
    pub fn create_with(
        path: &Path,
        width: u32,
        height: u32,
        fps_num: u32,
        fps_den: u32,
        open: &crate::run::disk::SinkOpener,
    ) -> Result<Self, AviError> {
        let io = |e| AviError::Io {
            path: path.to_path_buf(),
            source: e,
        };
        let f = open(path).map_err(io)?;
        let mut w = Self {
            out: crate::run::disk::Appender::new(f, 1 << 20),
            path: path.to_path_buf(),
            width,
            height,
            fps_num: fps_num.max(1),
            fps_den: fps_den.max(1),
            movi_start: 0,
            pos: 0,
            index: Vec::new(),
            max_frame: 0,
        };
        let header = w.header(0, 0, 0);
        w.out.push(&[&header]).map_err(io)?;
        w.pos = header.len() as u64;
        // 'movi' fourcc sits 4 bytes before the end of the header.
        w.movi_start = w.pos - 4;
        Ok(w)
    }

    fn header(&self, riff_size: u32, frames: u32, movi_size: u32) -> Vec<u8> {
        let us_per_frame = (1e6 * self.fps_den as f64 / self.fps_num as f64).round() as u32;
        let mut avih = Vec::new();
        for v in [
            us_per_frame,
            self.max_frame
                .saturating_mul(self.fps_num / self.fps_den.max(1))
                .max(1),
            0,
            AVIF_HASINDEX,
            frames,
            0,
            1,
            self.max_frame.max(1 << 16),
            self.width,
            self.height,
            0,
            0,
            0,
            0,
        ] {
            avih.extend_from_slice(&le32(v));
        }
        let mut strh = Vec::new();
        strh.extend_from_slice(b"vidsMJPG");
        for v in [
            0u32,
            0,
            0,
            self.fps_den,
            self.fps_num,
            0,
            frames,
            self.max_frame.max(1 << 16),
            u32::MAX,
            0,
        ] {
            strh.extend_from_slice(&le32(v));
        }
        for v in [0u16, 0, self.width as u16, self.height as u16] {
            strh.extend_from_slice(&v.to_le_bytes());
        }
        let mut strf = Vec::new();
        strf.extend_from_slice(&le32(40));
        strf.extend_from_slice(&(self.width as i32).to_le_bytes());
        strf.extend_from_slice(&(self.height as i32).to_le_bytes());
        strf.extend_from_slice(&1u16.to_le_bytes());
        strf.extend_from_slice(&24u16.to_le_bytes());
        strf.extend_from_slice(b"MJPG");
        for v in [self.width * self.height * 3, 0, 0, 0, 0] {
            strf.extend_from_slice(&le32(v));
        }
        let chunk = |id: &[u8; 4], body: &[u8]| -> Vec<u8> {
            let mut c = Vec::with_capacity(8 + body.len());
            c.extend_from_slice(id);
            c.extend_from_slice(&le32(body.len() as u32));
            c.extend_from_slice(body);
            c
        };
        let list = |kind: &[u8; 4], body: &[u8]| -> Vec<u8> {
            let mut b = Vec::with_capacity(4 + body.len());
            b.extend_from_slice(kind);
            b.extend_from_slice(body);
            chunk(b"LIST", &b)
        };
        let mut strl_body = chunk(b"strh", &strh);
        strl_body.extend(chunk(b"strf", &strf));
        let mut hdrl_body = chunk(b"avih", &avih);
        hdrl_body.extend(list(b"strl", &strl_body));
        let hdrl = list(b"hdrl", &hdrl_body);
        let mut h = Vec::new();
        h.extend_from_slice(b"RIFF");
        h.extend_from_slice(&le32(riff_size));
        h.extend_from_slice(b"AVI ");
        h.extend(hdrl);
        h.extend_from_slice(b"LIST");
        h.extend_from_slice(&le32(movi_size));
        h.extend_from_slice(b"movi");
        h
    }

    pub fn frames(&self) -> usize {
        self.index.len()
    }

    /// Appends one JPEG frame.
    pub fn push(&mut self, jpeg: &[u8]) -> Result<(), AviError> {
        let len = jpeg.len() as u32;
        let padded = (len + 1) & !1;
        if self.pos + 8 + padded as u64 + 16 * (self.index.len() as u64 + 1) > MAX_FILE_BYTES {
            return Err(AviError::TooLarge);
        }
        let io = |e| AviError::Io {
            path: self.path.clone(),
            source: e,
        };
        let offset = (self.pos - self.movi_start) as u32;
        let pad: &[u8] = if padded != len { &[0] } else { &[] };
        self.out
            .push(&[b"00dc", &le32(len), jpeg, pad])
            .map_err(io)?;
        self.pos += 8 + padded as u64;
        self.index.push((offset, len));
        self.max_frame = self.max_frame.max(len);
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), AviError> {
        self.out.flush().map_err(|e| AviError::Io {
            path: self.path.clone(),
            source: e,
        })
    }

    /// Whole frames on disk (after a failed write: those kept).
    pub fn frames_on_disk(&self) -> u64 {
        self.out.committed_records.saturating_sub(1)
    }

    /// Set once a write failed: what the file kept and lost.
    pub fn failure(&self) -> Option<&crate::run::disk::AppendFailure> {
        self.out.failure()
    }

    /// Stops writing without flushing or indexing (the run was cut
    /// earlier); the reader's scan recovers the frames on disk.
    pub fn abandon(&mut self) {
        self.out.abandon();
    }

    /// Writes the index and patches the header's sizes and counts.
    pub fn finish(mut self) -> Result<usize, AviError> {
        let io = |p: &Path, e| AviError::Io {
            path: p.to_path_buf(),
            source: e,
        };
        let mut idx = Vec::with_capacity(8 + 16 * self.index.len());
        idx.extend_from_slice(b"idx1");
        idx.extend_from_slice(&le32(16 * self.index.len() as u32));
        for &(off, len) in &self.index {
            idx.extend_from_slice(b"00dc");
            idx.extend_from_slice(&le32(AVIIF_KEYFRAME));
            idx.extend_from_slice(&le32(off));
            idx.extend_from_slice(&le32(len));
        }
        self.out.push(&[&idx]).map_err(|e| io(&self.path, e))?;
        self.out.flush().map_err(|e| io(&self.path, e))?;
        let movi_size = (self.pos - self.movi_start) as u32;
        let riff_size = (self.pos + idx.len() as u64 - 8) as u32;
        let header = self.header(riff_size, self.index.len() as u32, movi_size);
        let path = self.path.clone();
        let f = self.out.sink_mut();
        f.seek(SeekFrom::Start(0)).map_err(|e| io(&path, e))?;
        f.write_all(&header).map_err(|e| io(&path, e))?;
        f.sync_all().map_err(|e| io(&path, e))?;
        Ok(self.index.len())
    }
}

/// Random access to the frames of an MJPEG AVI.
#[derive(Debug)]
pub struct AviReader {
    file: BufReader<File>,
    path: PathBuf,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// (absolute offset of the JPEG bytes, length).
    frames: Vec<(u64, u32)>,
    /// The index was missing (a cut-short file) and was rebuilt by a scan.
    pub repaired: bool,
    /// Where the `movi` fourcc is (index offsets count from it).
    movi_fourcc: u64,
}

impl AviReader {
    pub fn open(path: &Path) -> Result<Self, AviError> {
        let io = |e| AviError::Io {
            path: path.to_path_buf(),
            source: e,
        };
        let fmt = |reason: &str| AviError::Format {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        };
        let f = File::open(path).map_err(io)?;
        let file_len = f.metadata().map_err(io)?.len();
        let mut file = BufReader::new(f);
        let mut head = [0u8; 12];
        file.read_exact(&mut head)
            .map_err(|_| fmt("shorter than a RIFF header"))?;
        if &head[0..4] != b"RIFF" || &head[8..12] != b"AVI " {
            return Err(fmt("no RIFF/AVI signature"));
        }
        let (mut width, mut height, mut fps) = (0u32, 0u32, 0.0);
        let mut movi: Option<(u64, u64)> = None;
        let mut idx1: Option<(u64, u32)> = None;
        let mut pos = 12u64;
        // Walk the top-level chunks; read what we need from hdrl.
        while pos + 8 <= file_len {
            file.seek(SeekFrom::Start(pos)).map_err(io)?;
            let mut ck = [0u8; 12];
            if file.read_exact(&mut ck[..8]).is_err() {
                break;
            }
            let size = u32::from_le_bytes([ck[4], ck[5], ck[6], ck[7]]) as u64;
            let id = [ck[0], ck[1], ck[2], ck[3]];
            if &id == b"LIST" {
                file.read_exact(&mut ck[8..12])
                    .map_err(|_| fmt("truncated LIST"))?;
                let kind = [ck[8], ck[9], ck[10], ck[11]];
                if &kind == b"hdrl" {
                    let mut body = vec![0u8; size.saturating_sub(4).min(1 << 16) as usize];
                    file.read_exact(&mut body)
                        .map_err(|_| fmt("truncated hdrl"))?;
                    (width, height, fps) =
                        parse_hdrl(&body).ok_or_else(|| fmt("no readable video stream header"))?;
                } else if &kind == b"movi" {
                    // A crash leaves the size at 0: the list runs to the end.
                    let end = if size < 4 || pos + 8 + size > file_len {
                        file_len
                    } else {
                        pos + 8 + size
                    };
                    movi = Some((pos + 12, end));
                    if end == file_len {
                        break;
                    }
                }
            } else if &id == b"idx1" {
                idx1 = Some((pos + 8, size as u32));
            }
            pos += 8 + size + (size & 1);
        }
        let (movi_data, movi_end) = movi.ok_or_else(|| fmt("no movi list"))?;
        if fps <= 0.0 || width == 0 || height == 0 {
            return Err(fmt("no video stream header"));
        }
        let movi_fourcc = movi_data - 4;
        let mut frames = Vec::new();
        let mut repaired = false;
        if let Some((at, size)) = idx1 {
            // A damaged size can claim 4 GiB: check it against the file
            // before allocating.
            if at + size as u64 > file_len {
                return Err(fmt("truncated index"));
            }
            file.seek(SeekFrom::Start(at)).map_err(io)?;
            let mut idx = vec![0u8; size as usize];
            file.read_exact(&mut idx)
                .map_err(|_| fmt("truncated index"))?;
            for e in idx.chunks_exact(16) {
                if &e[0..2] == b"00" && &e[2..4] == b"dc" {
                    let off = u32::from_le_bytes([e[8], e[9], e[10], e[11]]) as u64;
                    let len = u32::from_le_bytes([e[12], e[13], e[14], e[15]]);
                    // Offsets are relative to the 'movi' fourcc.
                    frames.push((movi_fourcc + off + 8, len));
                }
            }
        } else {
            // Rebuild by walking the chunks; stop at the first broken one.
            repaired = true;
            let mut p = movi_data;
            while p + 8 <= movi_end {
                file.seek(SeekFrom::Start(p)).map_err(io)?;
                let mut ck = [0u8; 8];
                if file.read_exact(&mut ck).is_err() {
                    break;
                }
                let size = u32::from_le_bytes([ck[4], ck[5], ck[6], ck[7]]) as u64;
                if p + 8 + size > movi_end {
                    break;
                }
                if &ck[0..4] == b"00dc" {
                    frames.push((p + 8, size as u32));
                } else if &ck[0..4] == b"idx1" {
                    break;
                }
                p += 8 + size + (size & 1);
            }
        }
        Ok(Self {
            file,
            path: path.to_path_buf(),
            width,
            height,
            fps,
            frames,
            repaired,
            movi_fourcc,
        })
    }

    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// The JPEG bytes of frame `index`.
    pub fn read_jpeg(&mut self, index: usize) -> Result<Vec<u8>, AviError> {
        let &(at, len) = self.frames.get(index).ok_or(AviError::NoFrame {
            index,
            count: self.frames.len(),
        })?;
        // The length comes from the file (a damaged index can claim 4 GiB):
        // read what is there, growing the buffer with the data.
        let mut buf = Vec::new();
        self.file
            .seek(SeekFrom::Start(at))
            .and_then(|_| (&mut self.file).take(len as u64).read_to_end(&mut buf))
            .and_then(|n| {
                if n == len as usize {
                    Ok(())
                } else {
                    Err(std::io::ErrorKind::UnexpectedEof.into())
                }
            })
            .map_err(|e| AviError::Io {
                path: self.path.clone(),
                source: e,
            })?;
        Ok(buf)
    }

    /// The two fields of an interlaced frame, each line-doubled (even field
    /// first, exposed half a frame earlier): 25 interlaced frames per second
    /// play as 50 fields per second.
    pub fn decode_fields(
        &mut self,
        index: usize,
    ) -> Result<[crate::protocol::image::RgbImage; 2], String> {
        Ok(super::deinterlace(&self.decode(index)?))
    }

    /// Seeks to and decodes frame `index`.
    pub fn decode(&mut self, index: usize) -> Result<crate::protocol::image::RgbImage, String> {
        let j = self.read_jpeg(index).map_err(|e| e.to_string())?;
        crate::protocol::image::RgbImage::decode_jpeg(&j).map_err(|e| format!("frame {index}: {e}"))
    }
}

/// What [`repair_index`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IndexRepair {
    /// Whole frames in the file (all kept).
    pub frames: usize,
    /// Bytes after the last whole frame (a frame the crash cut) removed.
    pub cut_bytes: u64,
    /// The file had no index and now has one (false: it was whole).
    pub written: bool,
}

/// Makes a cut-short AVI whole again, in place: the bytes after the last
/// whole frame (part of a frame) are removed, the `idx1` index is appended
/// and the RIFF, `movi`, `avih` and `strh` sizes and counts are set, so that
/// every player and ffmpeg open it, not only this reader. A whole file is
/// left untouched.
pub fn repair_index(path: &Path) -> Result<IndexRepair, AviError> {
    let r = AviReader::open(path)?;
    if !r.repaired {
        return Ok(IndexRepair {
            frames: r.frame_count(),
            cut_bytes: 0,
            written: false,
        });
    }
    let io = |e| AviError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let movi_data = r.movi_fourcc + 4;
    let end = r
        .frames
        .last()
        .map_or(movi_data, |&(at, len)| at + len as u64 + (len as u64 & 1));
    let mut f = File::options()
        .read(true)
        .write(true)
        .open(path)
        .map_err(io)?;
    let file_len = f.metadata().map_err(io)?.len();
    let mut head = vec![0u8; r.movi_fourcc.min(1 << 16) as usize];
    f.read_exact(&mut head).map_err(io)?;
    f.set_len(end).map_err(io)?;
    let mut idx = Vec::with_capacity(8 + 16 * r.frames.len());
    idx.extend_from_slice(b"idx1");
    idx.extend_from_slice(&le32(16 * r.frames.len() as u32));
    for &(at, len) in &r.frames {
        idx.extend_from_slice(b"00dc");
        idx.extend_from_slice(&le32(AVIIF_KEYFRAME));
        idx.extend_from_slice(&le32((at - 8 - r.movi_fourcc) as u32));
        idx.extend_from_slice(&le32(len));
    }
    f.seek(SeekFrom::Start(end)).map_err(io)?;
    f.write_all(&idx).map_err(io)?;
    let mut patch = |at: u64, v: u32| -> Result<(), AviError> {
        f.seek(SeekFrom::Start(at)).map_err(io)?;
        f.write_all(&le32(v)).map_err(io)
    };
    let n = r.frames.len() as u32;
    patch(4, (end + idx.len() as u64 - 8) as u32)?;
    patch(r.movi_fourcc - 4, (end - r.movi_fourcc) as u32)?;
    let find = |tag: &[u8; 4]| head.windows(4).position(|w| w == tag).map(|p| p as u64);
    if let Some(p) = find(b"avih") {
        patch(p + 8 + 16, n)?;
    }
    if let Some(p) = find(b"strh") {
        patch(p + 8 + 32, n)?;
    }
    f.sync_all().map_err(io)?;
    Ok(IndexRepair {
        frames: r.frames.len(),
        cut_bytes: file_len - end,
        written: true,
    })
}

fn parse_hdrl(body: &[u8]) -> Option<(u32, u32, f64)> {
    let u32_at = |b: &[u8], i: usize| {
        b.get(i..i + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    };
    let find = |b: &[u8], id: &[u8; 4]| b.windows(4).position(|w| w == id);
    let a = find(body, b"avih")?;
    let width = u32_at(body, a + 8 + 32)?;
    let height = u32_at(body, a + 8 + 36)?;
    let s = find(body, b"strh")?;
    let strh = body.get(s + 8..)?;
    if strh.get(0..4)? != b"vids" {
        return None;
    }
    let scale = u32_at(strh, 20)?;
    let rate = u32_at(strh, 24)?;
    if scale == 0 {
        return None;
    }
    Some((width, height, rate as f64 / scale as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::image::RgbImage;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("poolside-avi-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn frame(k: usize) -> Vec<u8> {
        let mut img = RgbImage::new(32, 24);
        for x in 0..32 {
            img.set(x, k % 24, [255, 255, 255]);
        }
        img.encode_jpeg(80).unwrap()
    }

    #[test]
    fn write_read_round_trip() {
        let d = tmp("rt");
        let p = d.join("v.avi");
        let mut w = AviWriter::create(&p, 32, 24, 50, 1).unwrap();
        let frames: Vec<Vec<u8>> = (0..30).map(frame).collect();
        for f in &frames {
            w.push(f).unwrap();
        }
        assert_eq!(w.finish().unwrap(), 30);
        let mut r = AviReader::open(&p).unwrap();
        assert_eq!(
            (r.width, r.height, r.fps, r.frame_count()),
            (32, 24, 50.0, 30)
        );
        assert!(!r.repaired);
        for k in [0, 17, 29, 3] {
            assert_eq!(r.read_jpeg(k).unwrap(), frames[k]);
        }
        assert!(r.read_jpeg(30).is_err());
        let img = r.decode(5).unwrap();
        assert!(img.get(0, 5)[0] > 200);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn cut_short_file_is_repaired() {
        let d = tmp("cut");
        let p = d.join("v.avi");
        let mut w = AviWriter::create(&p, 32, 24, 25, 1).unwrap();
        let frames: Vec<Vec<u8>> = (0..10).map(frame).collect();
        for f in &frames {
            w.push(f).unwrap();
        }
        w.flush().unwrap();
        drop(w);
        // Cut inside the last frame, as a crash would.
        let len = std::fs::metadata(&p).unwrap().len();
        let f = File::options().write(true).open(&p).unwrap();
        f.set_len(len - 100).unwrap();
        let mut r = AviReader::open(&p).unwrap();
        assert!(r.repaired);
        assert_eq!(r.frame_count(), 9);
        assert_eq!(r.read_jpeg(8).unwrap(), frames[8]);
        drop(r);
        // Repaired in place: whole again, same frames, the cut frame's
        // bytes gone; a second repair finds nothing to do.
        let fix = repair_index(&p).unwrap();
        assert_eq!((fix.frames, fix.written), (9, true));
        let part = frames[9].len() as u64 + 8 - 100 + 1;
        assert!(fix.cut_bytes.abs_diff(part) <= 1, "{fix:?} vs {part}");
        let mut r = AviReader::open(&p).unwrap();
        assert!(!r.repaired);
        assert_eq!(r.frame_count(), 9);
        for k in 0..9 {
            assert_eq!(r.read_jpeg(k).unwrap(), frames[k]);
        }
        assert!(!repair_index(&p).unwrap().written);
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// Found by `poolside bench fuzz --target avi`: an index size or a
    /// frame length claiming 4 GiB was allocated before it was read.
    #[test]
    fn sizes_claiming_gigabytes_are_errors() {
        let d = tmp("huge");
        let p = d.join("v.avi");
        let mut w = AviWriter::create(&p, 32, 24, 25, 1).unwrap();
        for k in 0..3 {
            w.push(&frame(k)).unwrap();
        }
        w.finish().unwrap();
        let good = std::fs::read(&p).unwrap();
        let idx1 = good.windows(4).rposition(|w| w == b"idx1").unwrap();
        let mut bad = good.clone();
        bad[idx1 + 4..idx1 + 8].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&p, &bad).unwrap();
        let e = AviReader::open(&p).unwrap_err().to_string();
        assert!(e.contains("truncated index"), "{e}");
        // The second entry's length: 4 GiB - 1.
        let mut bad = good;
        let len_at = idx1 + 8 + 16 + 12;
        bad[len_at..len_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&p, &bad).unwrap();
        let mut r = AviReader::open(&p).unwrap();
        assert_eq!(r.frame_count(), 3);
        assert!(r.read_jpeg(0).is_ok());
        assert!(r.read_jpeg(1).is_err());
        assert!(r.read_jpeg(2).is_ok());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn garbage_is_an_error() {
        let d = tmp("junk");
        let p = d.join("v.avi");
        std::fs::write(&p, b"RIFF\x10\0\0\0WAVEfmt ").unwrap();
        assert!(
            AviReader::open(&p)
                .unwrap_err()
                .to_string()
                .contains("not an MJPEG AVI")
        );
        std::fs::write(&p, b"").unwrap();
        assert!(AviReader::open(&p).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
