//! V4L2 capture on Linux through plain ioctls: the kernel structures are
//! declared here by hand (checked against `<linux/videodev2.h>` by the
//! tests), so building needs no generated bindings and no libclang. Only
//! what the camera needs: query, pick MJPEG or YUYV, set size and frame
//! rate, memory-mapped streaming with the driver's timestamps and sequence
//! numbers.
//!
//! The ioctl numbers use the generic encoding (x86, ARM, RISC-V); PowerPC,
//! MIPS and SPARC encode directions differently and are not supported.

use std::ffi::c_void;
use std::fs::{File, OpenOptions};
use std::io;
use std::os::unix::fs::OpenOptionsExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::Duration;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum V4l2Error {
    #[error("cannot open {path}: {source}")]
    Open { path: PathBuf, source: io::Error },
    #[error("{path} is not a V4L2 device ({source})")]
    NotV4l2 { path: PathBuf, source: io::Error },
    #[error("{path} ({card}) is not a video capture device with streaming")]
    NotCapture { path: PathBuf, card: String },
    #[error("{path} offers neither MJPEG nor YUYV (it offers {offered})")]
    NoFormat { path: PathBuf, offered: String },
    #[error("{path}: {what} failed: {source}")]
    Ioctl {
        path: PathBuf,
        what: &'static str,
        source: io::Error,
    },
}

// --- The kernel's structures (include/uapi/linux/videodev2.h). ---

#[repr(C)]
#[derive(Clone, Copy)]
pub(crate) struct Capability {
    pub driver: [u8; 16],
    pub card: [u8; 32],
    pub bus_info: [u8; 32],
    pub version: u32,
    pub capabilities: u32,
    pub device_caps: u32,
    pub reserved: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(crate) struct FmtDesc {
    pub index: u32,
    pub type_: u32,
    pub flags: u32,
    pub description: [u8; 32],
    pub pixelformat: u32,
    pub mbus_code: u32,
    pub reserved: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct PixFormat {
    pub width: u32,
    pub height: u32,
    pub pixelformat: u32,
    pub field: u32,
    pub bytesperline: u32,
    pub sizeimage: u32,
    pub colorspace: u32,
    pub priv_: u32,
    pub flags: u32,
    pub ycbcr_enc: u32,
    pub quantization: u32,
    pub xfer_func: u32,
}

/// The format union is 200 bytes; other members hold pointers, so it is
/// pointer-aligned (the structure is 208 bytes on 64-bit targets).
#[repr(C)]
#[derive(Clone, Copy)]
pub(crate) union FormatUnion {
    pub pix: PixFormat,
    pub raw: [u8; 200],
    pub align: [usize; 200 / std::mem::size_of::<usize>()],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(crate) struct Format {
    pub type_: u32,
    pub fmt: FormatUnion,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Fract {
    pub numerator: u32,
    pub denominator: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
pub(crate) struct CaptureParm {
    pub capability: u32,
    pub capturemode: u32,
    pub timeperframe: Fract,
    pub extendedmode: u32,
    pub readbuffers: u32,
    pub reserved: [u32; 4],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(crate) union ParmUnion {
    pub capture: CaptureParm,
    pub raw: [u8; 200],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(crate) struct StreamParm {
    pub type_: u32,
    pub parm: ParmUnion,
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
pub(crate) struct RequestBuffers {
    pub count: u32,
    pub type_: u32,
    pub memory: u32,
    pub capabilities: u32,
    pub flags: u8,
    pub reserved: [u8; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Default)]
pub(crate) struct Timecode {
    pub type_: u32,
    pub flags: u32,
    pub frames: u8,
    pub seconds: u8,
    pub minutes: u8,
    pub hours: u8,
    pub userbits: [u8; 4],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(crate) union BufferM {
    pub offset: u32,
    pub userptr: libc::c_ulong,
    pub planes: *mut c_void,
    pub fd: i32,
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(crate) struct Buffer {
    pub index: u32,
    pub type_: u32,
    pub bytesused: u32,
    pub flags: u32,
    pub field: u32,
    pub timestamp: libc::timeval,
    pub timecode: Timecode,
    pub sequence: u32,
    pub memory: u32,
    pub m: BufferM,
    pub length: u32,
    pub reserved2: u32,
    pub request_fd: i32,
}

/// All-zero is a valid value of each structure above (integers, arrays and
/// unions of them; a null pointer), as the kernel's C callers use them.
fn zeroed<T: Copy>() -> T {
    // SAFETY: only instantiated with the plain-data structures above.
    unsafe { std::mem::zeroed() }
}

pub(crate) const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
pub(crate) const MEMORY_MMAP: u32 = 1;
pub(crate) const FIELD_ANY: u32 = 0;
pub(crate) const CAP_VIDEO_CAPTURE: u32 = 0x1;
pub(crate) const CAP_STREAMING: u32 = 0x0400_0000;
pub(crate) const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
pub(crate) const CAP_TIMEPERFRAME: u32 = 0x1000;
pub(crate) const BUF_FLAG_ERROR: u32 = 0x40;
pub(crate) const BUF_FLAG_TIMESTAMP_MASK: u32 = 0xe000;
pub(crate) const BUF_FLAG_TIMESTAMP_MONOTONIC: u32 = 0x2000;

pub const fn fourcc(code: &[u8; 4]) -> u32 {
    (code[0] as u32) | (code[1] as u32) << 8 | (code[2] as u32) << 16 | (code[3] as u32) << 24
}
pub const PIX_FMT_MJPEG: u32 = fourcc(b"MJPG");
pub const PIX_FMT_YUYV: u32 = fourcc(b"YUYV");

pub fn fourcc_name(code: u32) -> String {
    code.to_le_bytes()
        .iter()
        .map(|&b| if b.is_ascii_graphic() { b as char } else { '?' })
        .collect()
}

// --- ioctl request numbers: _IOC(dir, 'V', nr, size). ---

const IOC_WRITE: u32 = 1;
const IOC_READ: u32 = 2;
const fn ioc(dir: u32, nr: u32, size: usize) -> u32 {
    (dir << 30) | ((size as u32) << 16) | ((b'V' as u32) << 8) | nr
}
const fn iowr<T>(nr: u32) -> u32 {
    ioc(IOC_READ | IOC_WRITE, nr, std::mem::size_of::<T>())
}
pub(crate) const VIDIOC_QUERYCAP: u32 = ioc(IOC_READ, 0, std::mem::size_of::<Capability>());
pub(crate) const VIDIOC_ENUM_FMT: u32 = iowr::<FmtDesc>(2);
pub(crate) const VIDIOC_S_FMT: u32 = iowr::<Format>(5);
pub(crate) const VIDIOC_REQBUFS: u32 = iowr::<RequestBuffers>(8);
pub(crate) const VIDIOC_QUERYBUF: u32 = iowr::<Buffer>(9);
pub(crate) const VIDIOC_QBUF: u32 = iowr::<Buffer>(15);
pub(crate) const VIDIOC_DQBUF: u32 = iowr::<Buffer>(17);
pub(crate) const VIDIOC_STREAMON: u32 = ioc(IOC_WRITE, 18, std::mem::size_of::<i32>());
pub(crate) const VIDIOC_STREAMOFF: u32 = ioc(IOC_WRITE, 19, std::mem::size_of::<i32>());
pub(crate) const VIDIOC_G_PARM: u32 = iowr::<StreamParm>(21);
pub(crate) const VIDIOC_S_PARM: u32 = iowr::<StreamParm>(22);

/// One ioctl, retried on EINTR.
fn xioctl<T>(file: &File, request: u32, arg: &mut T) -> io::Result<()> {
    loop {
        // SAFETY: `arg` is the structure the request number encodes (its
        // size is part of the number), valid for reads and writes.
        let r = unsafe {
            libc::ioctl(
                file.as_raw_fd(),
                request as libc::Ioctl,
                arg as *mut T as *mut c_void,
            )
        };
        if r != -1 {
            return Ok(());
        }
        let e = io::Error::last_os_error();
        if e.kind() != io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

fn c_text(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// The format the driver settled on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameFormat {
    pub width: u32,
    pub height: u32,
    pub fourcc: u32,
    /// Bytes per row (YUYV rows may be padded).
    pub stride: u32,
}

/// An open capture device.
pub struct Device {
    file: File,
    path: PathBuf,
    pub card: String,
    pub driver: String,
    pub bus: String,
}

impl Device {
    /// Opens `path` and checks that it is a V4L2 capture device that
    /// streams.
    pub fn open(path: &Path) -> Result<Self, V4l2Error> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC)
            .open(path)
            .map_err(|source| V4l2Error::Open {
                path: path.into(),
                source,
            })?;
        let mut cap: Capability = zeroed();
        xioctl(&file, VIDIOC_QUERYCAP, &mut cap).map_err(|source| V4l2Error::NotV4l2 {
            path: path.into(),
            source,
        })?;
        let caps = if cap.capabilities & CAP_DEVICE_CAPS != 0 {
            cap.device_caps
        } else {
            cap.capabilities
        };
        let card = c_text(&cap.card);
        if caps & CAP_VIDEO_CAPTURE == 0 || caps & CAP_STREAMING == 0 {
            return Err(V4l2Error::NotCapture {
                path: path.into(),
                card,
            });
        }
        Ok(Self {
            file,
            path: path.into(),
            card,
            driver: c_text(&cap.driver),
            bus: c_text(&cap.bus_info),
        })
    }

    fn err(&self, what: &'static str) -> impl FnOnce(io::Error) -> V4l2Error + '_ {
        move |source| V4l2Error::Ioctl {
            path: self.path.clone(),
            what,
            source,
        }
    }

    /// The pixel formats the device offers (fourcc codes).
    pub fn formats(&self) -> Result<Vec<u32>, V4l2Error> {
        let mut out = Vec::new();
        for index in 0..64 {
            let mut d: FmtDesc = zeroed();
            d.index = index;
            d.type_ = BUF_TYPE_VIDEO_CAPTURE;
            match xioctl(&self.file, VIDIOC_ENUM_FMT, &mut d) {
                Ok(()) => out.push(d.pixelformat),
                // EINVAL ends the list.
                Err(e) if e.raw_os_error() == Some(libc::EINVAL) => break,
                Err(e) => return Err(self.err("VIDIOC_ENUM_FMT")(e)),
            }
        }
        Ok(out)
    }

    /// Asks for MJPEG (or else YUYV) at about `width`×`height`; returns
    /// what the driver chose.
    pub fn set_format(&self, width: u32, height: u32) -> Result<FrameFormat, V4l2Error> {
        let offered = self.formats()?;
        let Some(&fourcc) = [PIX_FMT_MJPEG, PIX_FMT_YUYV]
            .iter()
            .find(|f| offered.contains(f))
        else {
            return Err(V4l2Error::NoFormat {
                path: self.path.clone(),
                offered: offered
                    .iter()
                    .map(|&f| fourcc_name(f))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        };
        let mut f: Format = zeroed();
        f.type_ = BUF_TYPE_VIDEO_CAPTURE;
        f.fmt.pix = PixFormat {
            width,
            height,
            pixelformat: fourcc,
            field: FIELD_ANY,
            ..Default::default()
        };
        xioctl(&self.file, VIDIOC_S_FMT, &mut f).map_err(self.err("VIDIOC_S_FMT"))?;
        // SAFETY: the kernel fills the `pix` member for a capture type.
        let pix = unsafe { f.fmt.pix };
        Ok(FrameFormat {
            width: pix.width,
            height: pix.height,
            fourcc: pix.pixelformat,
            stride: pix.bytesperline,
        })
    }

    /// Asks for `fps` frames a second; returns the rate the driver set
    /// (None if it has no frame-rate control).
    pub fn set_fps(&self, fps: u32) -> Result<Option<f64>, V4l2Error> {
        let mut p: StreamParm = zeroed();
        p.type_ = BUF_TYPE_VIDEO_CAPTURE;
        // Some drivers have no frame-rate control at all: not an error.
        if xioctl(&self.file, VIDIOC_G_PARM, &mut p).is_err() {
            return Ok(None);
        }
        // SAFETY: `capture` is the member for a capture type.
        if unsafe { p.parm.capture.capability } & CAP_TIMEPERFRAME != 0 {
            p.parm.capture = CaptureParm {
                timeperframe: Fract {
                    numerator: 1,
                    denominator: fps.max(1),
                },
                ..Default::default()
            };
            xioctl(&self.file, VIDIOC_S_PARM, &mut p).map_err(self.err("VIDIOC_S_PARM"))?;
        }
        // SAFETY: as above.
        let t = unsafe { p.parm.capture.timeperframe };
        Ok((t.numerator > 0 && t.denominator > 0)
            .then(|| t.denominator as f64 / t.numerator as f64))
    }

    /// Starts streaming into `count` memory-mapped buffers.
    pub fn stream(self, count: u32) -> Result<Stream, V4l2Error> {
        let mut req = RequestBuffers {
            count,
            type_: BUF_TYPE_VIDEO_CAPTURE,
            memory: MEMORY_MMAP,
            ..Default::default()
        };
        xioctl(&self.file, VIDIOC_REQBUFS, &mut req).map_err(self.err("VIDIOC_REQBUFS"))?;
        let mut stream = Stream {
            dev: self,
            maps: Vec::new(),
            on: false,
        };
        for index in 0..req.count {
            let mut b = stream.empty_buffer();
            b.index = index;
            xioctl(&stream.dev.file, VIDIOC_QUERYBUF, &mut b)
                .map_err(stream.dev.err("VIDIOC_QUERYBUF"))?;
            // SAFETY: a fresh shared mapping of the driver's buffer at the
            // offset it gave; checked for failure; unmapped on drop.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    b.length as usize,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    stream.dev.file.as_raw_fd(),
                    b.m.offset as libc::off_t,
                )
            };
            if ptr == libc::MAP_FAILED {
                return Err(stream.dev.err("mmap")(io::Error::last_os_error()));
            }
            stream.maps.push((ptr as *mut u8, b.length as usize));
            xioctl(&stream.dev.file, VIDIOC_QBUF, &mut b).map_err(stream.dev.err("VIDIOC_QBUF"))?;
        }
        let mut t = BUF_TYPE_VIDEO_CAPTURE as i32;
        xioctl(&stream.dev.file, VIDIOC_STREAMON, &mut t)
            .map_err(stream.dev.err("VIDIOC_STREAMON"))?;
        stream.on = true;
        Ok(stream)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// What the driver says of one frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameMeta {
    /// The driver's frame counter (a gap is frames it dropped).
    pub sequence: u32,
    /// When the driver stamped the frame, on CLOCK_MONOTONIC (None if the
    /// driver uses another clock).
    pub monotonic: Option<Duration>,
    /// The driver marked the data as damaged.
    pub error: bool,
}

/// A streaming device; buffers are unmapped and the stream stopped on drop.
pub struct Stream {
    dev: Device,
    maps: Vec<(*mut u8, usize)>,
    on: bool,
}

impl Stream {
    fn empty_buffer(&self) -> Buffer {
        let mut b: Buffer = zeroed();
        b.type_ = BUF_TYPE_VIDEO_CAPTURE;
        b.memory = MEMORY_MMAP;
        b
    }

    /// Waits up to `timeout` for a frame and hands its bytes to `f` (then
    /// gives the buffer back to the driver). None on timeout.
    pub fn next<R>(
        &mut self,
        timeout: Duration,
        f: impl FnOnce(&[u8], FrameMeta) -> R,
    ) -> Result<Option<R>, V4l2Error> {
        let mut pfd = libc::pollfd {
            fd: self.dev.file.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd.
        let r = unsafe { libc::poll(&mut pfd, 1, timeout.as_millis().min(60_000) as i32) };
        if r < 0 {
            let e = io::Error::last_os_error();
            if e.kind() == io::ErrorKind::Interrupted {
                return Ok(None);
            }
            return Err(self.dev.err("poll")(e));
        }
        if r == 0 {
            return Ok(None);
        }
        if pfd.revents & (libc::POLLERR | libc::POLLHUP) != 0 {
            return Err(self.dev.err("poll")(io::Error::other(
                "the device went away or stopped streaming",
            )));
        }
        let mut b = self.empty_buffer();
        match xioctl(&self.dev.file, VIDIOC_DQBUF, &mut b) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
            Err(e) => return Err(self.dev.err("VIDIOC_DQBUF")(e)),
        }
        let Some(&(ptr, len)) = self.maps.get(b.index as usize) else {
            return Err(self.dev.err("VIDIOC_DQBUF")(io::Error::other(format!(
                "the driver returned buffer {} of {}",
                b.index,
                self.maps.len()
            ))));
        };
        let used = (b.bytesused as usize).min(len);
        // SAFETY: the mapping is `len` bytes long and the driver does not
        // write to a buffer until it is queued again below.
        let data = unsafe { std::slice::from_raw_parts(ptr, used) };
        let monotonic =
            (b.flags & BUF_FLAG_TIMESTAMP_MASK == BUF_FLAG_TIMESTAMP_MONOTONIC).then(|| {
                Duration::new(b.timestamp.tv_sec.max(0) as u64, 0)
                    + Duration::from_micros(b.timestamp.tv_usec.max(0) as u64)
            });
        let out = f(
            data,
            FrameMeta {
                sequence: b.sequence,
                monotonic,
                error: b.flags & BUF_FLAG_ERROR != 0,
            },
        );
        xioctl(&self.dev.file, VIDIOC_QBUF, &mut b).map_err(self.dev.err("VIDIOC_QBUF"))?;
        Ok(Some(out))
    }

    pub fn device(&self) -> &Device {
        &self.dev
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        if self.on {
            let mut t = BUF_TYPE_VIDEO_CAPTURE as i32;
            let _ = xioctl(&self.dev.file, VIDIOC_STREAMOFF, &mut t);
        }
        for &(ptr, len) in &self.maps {
            // SAFETY: mapped in `Device::stream` with this length; the
            // stream is off, so the driver no longer uses it.
            unsafe { libc::munmap(ptr as *mut c_void, len) };
        }
    }
}

/// CLOCK_MONOTONIC now (the clock of the drivers' timestamps and of Rust's
/// `Instant` on Linux).
pub fn monotonic_now() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    Duration::new(
        ts.tv_sec.max(0) as u64,
        ts.tv_nsec.clamp(0, 999_999_999) as u32,
    )
}

/// Capture devices as /dev/videoN: (N, card name, "path, driver, bus").
pub fn list() -> Vec<(u32, String, String)> {
    let mut out: Vec<_> = std::fs::read_dir("/dev")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let n: u32 = name.strip_prefix("video")?.parse().ok()?;
            let dev = Device::open(&e.path()).ok()?;
            Some((
                n,
                dev.card.clone(),
                format!("{}, {}, {}", e.path().display(), dev.driver, dev.bus),
            ))
        })
        .collect();
    out.sort_by_key(|c| c.0);
    out
}

/// Packed YUYV rows of `stride` bytes (padding after `width` × 2 bytes) to
/// tight rows, as `RgbImage::from_yuyv` takes them.
pub fn tight_yuyv(width: usize, height: usize, stride: usize, data: &[u8]) -> Option<Vec<u8>> {
    let row = width * 2;
    let stride = stride.max(row);
    if !width.is_multiple_of(2) || data.len() < stride * height.saturating_sub(1) + row {
        return None;
    }
    if stride == row {
        return Some(data[..row * height].to_vec());
    }
    Some(
        (0..height)
            .flat_map(|y| &data[y * stride..y * stride + row])
            .copied()
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    /// The layouts the kernel uses on 64-bit Linux (x86_64, aarch64), as
    /// gcc prints them from videodev2.h (the next test redoes this live).
    #[cfg(target_pointer_width = "64")]
    #[test]
    fn structures_have_the_kernels_sizes_and_offsets() {
        assert_eq!(size_of::<Capability>(), 104);
        assert_eq!(offset_of!(Capability, device_caps), 88);
        assert_eq!(size_of::<FmtDesc>(), 64);
        assert_eq!(offset_of!(FmtDesc, pixelformat), 44);
        assert_eq!(size_of::<PixFormat>(), 48);
        assert_eq!(size_of::<Format>(), 208);
        assert_eq!(offset_of!(Format, fmt), 8);
        assert_eq!(size_of::<StreamParm>(), 204);
        assert_eq!(size_of::<CaptureParm>(), 40);
        assert_eq!(offset_of!(CaptureParm, timeperframe), 8);
        assert_eq!(size_of::<RequestBuffers>(), 20);
        assert_eq!(size_of::<Buffer>(), 88);
        assert_eq!(offset_of!(Buffer, timestamp), 24);
        assert_eq!(offset_of!(Buffer, sequence), 56);
        assert_eq!(offset_of!(Buffer, m), 64);
        assert_eq!(offset_of!(Buffer, length), 72);
        assert_eq!(VIDIOC_QUERYCAP, 0x8068_5600);
        assert_eq!(VIDIOC_ENUM_FMT, 0xc040_5602);
        assert_eq!(VIDIOC_S_FMT, 0xc0d0_5605);
        assert_eq!(VIDIOC_REQBUFS, 0xc014_5608);
        assert_eq!(VIDIOC_QUERYBUF, 0xc058_5609);
        assert_eq!(VIDIOC_QBUF, 0xc058_560f);
        assert_eq!(VIDIOC_DQBUF, 0xc058_5611);
        assert_eq!(VIDIOC_STREAMON, 0x4004_5612);
        assert_eq!(VIDIOC_STREAMOFF, 0x4004_5613);
        assert_eq!(VIDIOC_G_PARM, 0xc0cc_5615);
        assert_eq!(VIDIOC_S_PARM, 0xc0cc_5616);
        assert_eq!(PIX_FMT_MJPEG, 0x4750_4a4d);
        assert_eq!(PIX_FMT_YUYV, 0x5659_5559);
    }

    /// Every size, offset, request number and constant against the
    /// installed kernel header, compiled by the C compiler (the one the
    /// Rust toolchain links with; the header comes with libc6-dev).
    #[test]
    fn structures_match_the_installed_kernel_header() {
        let header = Path::new("/usr/include/linux/videodev2.h");
        if !header.exists() {
            use std::io::Write;
            let _ = writeln!(
                io::stderr(),
                "skipped: {} is not installed (linux-libc-dev)",
                header.display()
            );
            return;
        }
        let dir = std::env::temp_dir().join(format!("poolside-v4l2-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut c = String::from(
            "#include <stdio.h>\n#include <stddef.h>\n#include <linux/videodev2.h>\nint main(void){\n",
        );
        let mut want: Vec<(String, u64)> = Vec::new();
        let mut add = |expr: &str, value: u64| {
            c.push_str(&format!(
                "printf(\"%s %llu\\n\", \"{}\", (unsigned long long)({expr}));\n",
                want.len()
            ));
            want.push((expr.to_string(), value));
        };
        macro_rules! size {
            ($c:literal, $r:ty) => {
                add(concat!("sizeof(struct ", $c, ")"), size_of::<$r>() as u64)
            };
        }
        macro_rules! off {
            ($c:literal, $r:ty, $($f:ident).+ , $cf:literal) => {
                add(concat!("offsetof(struct ", $c, ", ", $cf, ")"), offset_of!($r, $($f).+) as u64)
            };
        }
        size!("v4l2_capability", Capability);
        off!("v4l2_capability", Capability, card, "card");
        off!("v4l2_capability", Capability, capabilities, "capabilities");
        off!("v4l2_capability", Capability, device_caps, "device_caps");
        size!("v4l2_fmtdesc", FmtDesc);
        off!("v4l2_fmtdesc", FmtDesc, pixelformat, "pixelformat");
        size!("v4l2_pix_format", PixFormat);
        off!("v4l2_pix_format", PixFormat, bytesperline, "bytesperline");
        off!("v4l2_pix_format", PixFormat, xfer_func, "xfer_func");
        size!("v4l2_format", Format);
        off!("v4l2_format", Format, fmt, "fmt");
        size!("v4l2_fract", Fract);
        size!("v4l2_captureparm", CaptureParm);
        off!(
            "v4l2_captureparm",
            CaptureParm,
            timeperframe,
            "timeperframe"
        );
        off!("v4l2_captureparm", CaptureParm, readbuffers, "readbuffers");
        size!("v4l2_streamparm", StreamParm);
        off!("v4l2_streamparm", StreamParm, parm, "parm");
        size!("v4l2_requestbuffers", RequestBuffers);
        off!("v4l2_requestbuffers", RequestBuffers, memory, "memory");
        size!("v4l2_buffer", Buffer);
        off!("v4l2_buffer", Buffer, bytesused, "bytesused");
        off!("v4l2_buffer", Buffer, flags, "flags");
        off!("v4l2_buffer", Buffer, timestamp, "timestamp");
        off!("v4l2_buffer", Buffer, timecode, "timecode");
        off!("v4l2_buffer", Buffer, sequence, "sequence");
        off!("v4l2_buffer", Buffer, memory, "memory");
        off!("v4l2_buffer", Buffer, m, "m");
        off!("v4l2_buffer", Buffer, length, "length");
        for (name, value) in [
            ("VIDIOC_QUERYCAP", VIDIOC_QUERYCAP),
            ("VIDIOC_ENUM_FMT", VIDIOC_ENUM_FMT),
            ("VIDIOC_S_FMT", VIDIOC_S_FMT),
            ("VIDIOC_REQBUFS", VIDIOC_REQBUFS),
            ("VIDIOC_QUERYBUF", VIDIOC_QUERYBUF),
            ("VIDIOC_QBUF", VIDIOC_QBUF),
            ("VIDIOC_DQBUF", VIDIOC_DQBUF),
            ("VIDIOC_STREAMON", VIDIOC_STREAMON),
            ("VIDIOC_STREAMOFF", VIDIOC_STREAMOFF),
            ("VIDIOC_G_PARM", VIDIOC_G_PARM),
            ("VIDIOC_S_PARM", VIDIOC_S_PARM),
            ("V4L2_PIX_FMT_MJPEG", PIX_FMT_MJPEG),
            ("V4L2_PIX_FMT_YUYV", PIX_FMT_YUYV),
            ("V4L2_BUF_TYPE_VIDEO_CAPTURE", BUF_TYPE_VIDEO_CAPTURE),
            ("V4L2_MEMORY_MMAP", MEMORY_MMAP),
            ("V4L2_FIELD_ANY", FIELD_ANY),
            ("V4L2_CAP_VIDEO_CAPTURE", CAP_VIDEO_CAPTURE),
            ("V4L2_CAP_STREAMING", CAP_STREAMING),
            ("V4L2_CAP_DEVICE_CAPS", CAP_DEVICE_CAPS),
            ("V4L2_CAP_TIMEPERFRAME", CAP_TIMEPERFRAME),
            ("V4L2_BUF_FLAG_ERROR", BUF_FLAG_ERROR),
            ("V4L2_BUF_FLAG_TIMESTAMP_MASK", BUF_FLAG_TIMESTAMP_MASK),
            (
                "V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC",
                BUF_FLAG_TIMESTAMP_MONOTONIC,
            ),
        ] {
            add(name, value as u64);
        }
        c.push_str("return 0;}\n");
        std::fs::write(dir.join("layout.c"), &c).unwrap();
        let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
        let built = std::process::Command::new(&cc)
            .arg("layout.c")
            .args(["-o", "layout"])
            .current_dir(&dir)
            .status()
            .unwrap_or_else(|e| panic!("{cc} (the C compiler the toolchain links with): {e}"));
        assert!(built.success(), "{cc} could not compile the layout check");
        let out = std::process::Command::new(dir.join("layout"))
            .output()
            .unwrap();
        let text = String::from_utf8(out.stdout).unwrap();
        let got: Vec<u64> = text
            .lines()
            .map(|l| l.split_once(' ').unwrap().1.parse().unwrap())
            .collect();
        assert_eq!(got.len(), want.len(), "{text}");
        let wrong: Vec<String> = want
            .iter()
            .zip(&got)
            .filter(|((_, rust), c)| *rust != **c)
            .map(|((expr, rust), c)| format!("{expr}: C {c}, Rust {rust}"))
            .collect();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(wrong.is_empty(), "{wrong:#?}");
    }

    #[test]
    fn a_missing_device_is_a_clear_error() {
        let e = Device::open(Path::new("/dev/video-that-is-not-there"))
            .err()
            .unwrap();
        assert!(matches!(e, V4l2Error::Open { .. }), "{e:?}");
        assert!(
            e.to_string()
                .contains("cannot open /dev/video-that-is-not-there"),
            "{e}"
        );
    }

    #[test]
    fn a_device_that_is_not_v4l2_is_a_clear_error() {
        // /dev/null opens, and answers VIDIOC_QUERYCAP with ENOTTY.
        let e = Device::open(Path::new("/dev/null")).err().unwrap();
        assert!(matches!(e, V4l2Error::NotV4l2 { .. }), "{e:?}");
        assert!(
            e.to_string().starts_with("/dev/null is not a V4L2 device"),
            "{e}"
        );
    }

    /// Two rows of two pixels with two bytes of padding per row; the RGB
    /// values worked by hand with BT.601 (R = Y + 1.402 V', G = Y − 0.344 U'
    /// − 0.714 V', B = Y + 1.772 U', U' = U − 128, V' = V − 128).
    #[test]
    fn padded_yuyv_rows_convert_to_the_hand_computed_pixels() {
        #[rustfmt::skip]
        let data = [
            // Y0  U   Y1   V   pad
            81, 90, 145, 240, 0xEE, 0xEE,
            41, 240, 210, 110, 0xEE, 0xEE,
        ];
        let tight = tight_yuyv(2, 2, 6, &data).unwrap();
        assert_eq!(tight, [81, 90, 145, 240, 41, 240, 210, 110]);
        let img = crate::protocol::image::RgbImage::from_yuyv(2, 2, &tight).unwrap();
        // U' = −38, V' = 112: R = 81 + 157.0 = 238, G = 81 + 13.1 − 80.0 =
        // 14, B = 81 − 67.3 = 14; the second pixel adds 64 to each (R
        // clamped from 302).
        assert_eq!(img.get(0, 0), [238, 14, 14]);
        assert_eq!(img.get(1, 0), [255, 78, 78]);
        // U' = 112, V' = −18: R = 41 − 25.2 = 16, G = 41 − 38.5 + 12.9 = 15,
        // B = 41 + 198.5 = 239 (239.46); the second: R = 185, G = 184,
        // B = 255 (clamped from 408.5).
        assert_eq!(img.get(0, 1), [16, 15, 239]);
        assert_eq!(img.get(1, 1), [185, 184, 255]);
        // A short buffer is refused, not read past.
        assert!(tight_yuyv(2, 2, 6, &data[..9]).is_none());
    }
}
