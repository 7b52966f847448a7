//! Shimmer kinematic calibration and its text file format.

use super::{ChannelId, DataPacket};

use std::collections::BTreeMap;
use std::fmt::Write as _;

use nalgebra::{Matrix3, Vector3};
use thiserror::Error;

pub const DEG_TO_RAD: f64 = std::f64::consts::PI / 180.0;
/// 1 gauss = 100 µT.
pub const GAUSS_TO_MICROTESLA: f64 = 100.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum CalibrationError {
    #[error("a value is not finite")]
    NonFinite,
    #[error("sensitivity of axis {axis} is zero")]
    ZeroSensitivity { axis: usize },
    #[error("alignment matrix is singular")]
    SingularAlignment,
}

/// Shimmer kinematic calibration: `a = R⁻¹ K⁻¹ (u − b)` with `b` the offset (raw
/// counts), `K = diag(sensitivity)` (counts per output unit) and `R` the alignment
/// matrix (rows = device axes), as Shimmer's docs and pyshimmer's example
/// (Ferraris et al. 1995). The output unit is whatever `sensitivity` is per:
/// Shimmer uses m/s² for accelerometers, °/s for the gyro, gauss for the magnetometer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    pub offset: [f64; 3],
    pub sensitivity: [f64; 3],
    pub alignment: [[f64; 3]; 3],
}

/// The alignment's inverse; `None` for a non-finite or (nearly) singular one:
/// |det| < 1e-12 is rejected, not only an exact zero as `try_inverse` would.
fn alignment_inverse(m: &[[f64; 3]; 3]) -> Option<Matrix3<f64>> {
    let a = Matrix3::from_fn(|r, k| m[r][k]);
    let det = a.determinant();
    if !det.is_finite() || det.abs() < 1e-12 {
        return None;
    }
    a.try_inverse()
}

impl Calibration {
    pub fn validate(&self) -> Result<(), CalibrationError> {
        let all = self
            .offset
            .iter()
            .chain(&self.sensitivity)
            .chain(self.alignment.iter().flatten());
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err(CalibrationError::NonFinite);
        }
        if let Some(axis) = self.sensitivity.iter().position(|&s| s == 0.0) {
            return Err(CalibrationError::ZeroSensitivity { axis });
        }
        alignment_inverse(&self.alignment).ok_or(CalibrationError::SingularAlignment)?;
        Ok(())
    }

    /// Calibrated value in the sensitivity's unit; NaNs if the calibration is invalid
    /// (parsed files are validated, so only hand-built ones can be).
    pub fn apply(&self, raw: [f64; 3]) -> [f64; 3] {
        let Some(r_inv) = alignment_inverse(&self.alignment) else {
            return [f64::NAN; 3];
        };
        let scaled = Vector3::from_fn(|i, _| (raw[i] - self.offset[i]) / self.sensitivity[i]);
        let out = r_inv * scaled;
        [out.x, out.y, out.z]
    }

    fn diag(offset: f64, sens: [f64; 3], alignment: [[f64; 3]; 3]) -> Self {
        Calibration {
            offset: [offset; 3],
            sensitivity: sens,
            alignment,
        }
    }

    /// Shimmer3 default low-noise accel (±2 g), counts per m/s².
    pub fn default_accel_ln(chip: LnAccelChip) -> Self {
        const ALIGN: [[f64; 3]; 3] = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];
        match chip {
            LnAccelChip::Kxrb52042 => Self::diag(2047.0, [83.0; 3], ALIGN),
            LnAccelChip::Kxtc92050 => Self::diag(2253.0, [92.0; 3], ALIGN),
        }
    }

    /// Shimmer3 default wide-range accel (LSM303DLHC), counts per m/s².
    pub fn default_accel_wr(range: AccelWrRange) -> Self {
        const ALIGN: [[f64; 3]; 3] = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        let s = match range {
            AccelWrRange::G2 => 1631.0,
            AccelWrRange::G4 => 815.0,
            AccelWrRange::G8 => 408.0,
            // Not 204: the LSM303DLHC's ±16 g step is 12 mg/LSB, not 8.
            AccelWrRange::G16 => 135.0,
        };
        Self::diag(0.0, [s; 3], ALIGN)
    }

    /// Shimmer3 default gyro (MPU9150), counts per °/s.
    pub fn default_gyro(range: GyroRange) -> Self {
        const ALIGN: [[f64; 3]; 3] = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];
        let s = match range {
            GyroRange::Dps250 => 131.0,
            GyroRange::Dps500 => 65.5,
            GyroRange::Dps1000 => 32.8,
            GyroRange::Dps2000 => 16.4,
        };
        Self::diag(0.0, [s; 3], ALIGN)
    }

    /// Shimmer3 default magnetometer (LSM303DLHC datasheet gains), counts per gauss;
    /// Z has its own gain.
    pub fn default_mag(gain: MagGain) -> Self {
        const ALIGN: [[f64; 3]; 3] = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        let (xy, z) = match gain {
            MagGain::Ga1p3 => (1100.0, 980.0),
            MagGain::Ga1p9 => (855.0, 760.0),
            MagGain::Ga2p5 => (670.0, 600.0),
            MagGain::Ga4p0 => (450.0, 400.0),
            MagGain::Ga4p7 => (400.0, 355.0),
            MagGain::Ga5p6 => (330.0, 295.0),
            MagGain::Ga8p1 => (230.0, 205.0),
        };
        Self::diag(0.0, [xy, xy, z], ALIGN)
    }
}

/// Low-noise accelerometer part: Shimmer3 units before mid-2017 have the KXRB5-2042,
/// later ones the KXTC9-2050. The inquiry does not say which.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LnAccelChip {
    #[default]
    Kxrb52042,
    Kxtc92050,
}

impl LnAccelChip {
    pub fn name(self) -> &'static str {
        match self {
            LnAccelChip::Kxrb52042 => "kxrb5_2042",
            LnAccelChip::Kxtc92050 => "kxtc9_2050",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        [LnAccelChip::Kxrb52042, LnAccelChip::Kxtc92050]
            .into_iter()
            .find(|c| c.name() == name)
    }
}

/// Wide-range accel range; discriminant = firmware config code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum AccelWrRange {
    G2 = 0,
    G4 = 1,
    G8 = 2,
    G16 = 3,
}

/// Gyro range; discriminant = firmware config code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum GyroRange {
    Dps250 = 0,
    Dps500 = 1,
    Dps1000 = 2,
    Dps2000 = 3,
}

/// LSM303DLHC magnetometer gain (±full scale, gauss); discriminant = GN code 1..=7.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum MagGain {
    Ga1p3 = 1,
    Ga1p9 = 2,
    Ga2p5 = 3,
    Ga4p0 = 4,
    Ga4p7 = 5,
    Ga5p6 = 6,
    Ga8p1 = 7,
}

impl AccelWrRange {
    pub const ALL: [Self; 4] = [Self::G2, Self::G4, Self::G8, Self::G16];
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(usize::from(code)).copied()
    }
    fn tag(self) -> &'static str {
        ["2g", "4g", "8g", "16g"][self as usize]
    }
}

impl GyroRange {
    pub const ALL: [Self; 4] = [Self::Dps250, Self::Dps500, Self::Dps1000, Self::Dps2000];
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(usize::from(code)).copied()
    }
    fn tag(self) -> &'static str {
        ["250dps", "500dps", "1000dps", "2000dps"][self as usize]
    }
}

impl MagGain {
    pub const ALL: [Self; 7] = [
        Self::Ga1p3,
        Self::Ga1p9,
        Self::Ga2p5,
        Self::Ga4p0,
        Self::Ga4p7,
        Self::Ga5p6,
        Self::Ga8p1,
    ];
    /// Code 0 is not a valid LSM303DLHC gain (the firmware leaves it 0 when unset).
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(usize::from(code).checked_sub(1)?).copied()
    }
    fn tag(self) -> &'static str {
        [
            "1p3ga", "1p9ga", "2p5ga", "4p0ga", "4p7ga", "5p6ga", "8p1ga",
        ][self as usize - 1]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorRanges {
    pub accel_wr: AccelWrRange,
    pub gyro: GyroRange,
    /// `None` when the config bytes hold gain code 0.
    pub mag: Option<MagGain>,
}

impl SensorRanges {
    pub fn from_config_bytes(cfg: &[u8; 4]) -> Self {
        SensorRanges {
            accel_wr: AccelWrRange::from_code((cfg[0] >> 2) & 0x03).unwrap_or(AccelWrRange::G2),
            gyro: GyroRange::from_code(cfg[2] & 0x03).unwrap_or(GyroRange::Dps250),
            mag: MagGain::from_code((cfg[2] >> 5) & 0x07),
        }
    }

    /// Set the range bits in config bytes, leaving the other bits alone.
    pub fn write_config_bytes(&self, cfg: &mut [u8; 4]) {
        cfg[0] = (cfg[0] & !0x0C) | ((self.accel_wr as u8) << 2);
        let mag = self.mag.map_or(0, |g| g as u8);
        cfg[2] = (cfg[2] & !0xE3) | (mag << 5) | self.gyro as u8;
    }
}

/// A section of the calibration file: one sensor at one range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum CalSection {
    AccelLn,
    AccelWr(AccelWrRange),
    Gyro(GyroRange),
    Mag(MagGain),
}

impl CalSection {
    pub fn all() -> impl Iterator<Item = CalSection> {
        std::iter::once(CalSection::AccelLn)
            .chain(AccelWrRange::ALL.into_iter().map(CalSection::AccelWr))
            .chain(GyroRange::ALL.into_iter().map(CalSection::Gyro))
            .chain(MagGain::ALL.into_iter().map(CalSection::Mag))
    }

    /// `accel_ln`, `accel_wr_2g`…`accel_wr_16g`, `gyro_250dps`…`gyro_2000dps`,
    /// `mag_1p3ga`, `mag_1p9ga`, `mag_2p5ga`, `mag_4p0ga`, `mag_4p7ga`, `mag_5p6ga`, `mag_8p1ga`.
    pub fn name(self) -> String {
        match self {
            CalSection::AccelLn => "accel_ln".to_string(),
            CalSection::AccelWr(r) => format!("accel_wr_{}", r.tag()),
            CalSection::Gyro(r) => format!("gyro_{}", r.tag()),
            CalSection::Mag(g) => format!("mag_{}", g.tag()),
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::all().find(|s| s.name() == name)
    }

    pub fn default_calibration(self, chip: LnAccelChip) -> Calibration {
        match self {
            CalSection::AccelLn => Calibration::default_accel_ln(chip),
            CalSection::AccelWr(r) => Calibration::default_accel_wr(r),
            CalSection::Gyro(r) => Calibration::default_gyro(r),
            CalSection::Mag(g) => Calibration::default_mag(g),
        }
    }
}

pub const CALIBRATION_FORMAT_ID: &str = "poolside-shimmer3-calibration/1";

#[derive(Debug, Clone, PartialEq, Error)]
pub enum CalibrationFileError {
    #[error("the file has no settings; it must start with `format = {CALIBRATION_FORMAT_ID}`")]
    Empty,
    #[error("line {line}: expected `key = value`, `[section]`, a comment or a blank line")]
    Syntax { line: usize },
    #[error("line {line}: the first setting must be `format = {CALIBRATION_FORMAT_ID}`")]
    MissingFormat { line: usize },
    #[error("line {line}: unsupported format `{found}` (expected `{CALIBRATION_FORMAT_ID}`)")]
    UnsupportedFormat { line: usize, found: String },
    #[error("line {line}: unknown section `[{name}]`")]
    UnknownSection { line: usize, name: String },
    #[error("line {line}: section `[{name}]` appears twice")]
    DuplicateSection { line: usize, name: String },
    #[error("line {line}: unknown key `{key}`")]
    UnknownKey { line: usize, key: String },
    #[error("line {line}: `{key}` is given twice")]
    DuplicateKey { line: usize, key: String },
    #[error("line {line}: `{key}` needs {expected} numbers, found {found}")]
    WrongCount {
        line: usize,
        key: String,
        expected: usize,
        found: usize,
    },
    #[error("line {line}: `{text}` is not a finite number")]
    BadNumber { line: usize, text: String },
    #[error(
        "line {line}: unknown low-noise accelerometer chip `{value}` (kxrb5_2042 or kxtc9_2050)"
    )]
    UnknownChip { line: usize, value: String },
    #[error("section `[{section}]` lacks `{key}`")]
    MissingKey { section: String, key: &'static str },
    #[error("section `[{section}]`: {source}")]
    Invalid {
        section: String,
        #[source]
        source: CalibrationError,
    },
}

/// Per-device calibration: defaults plus the sections a file overrides.
///
/// File format (UTF-8 text, one setting a line; `#` starts a comment):
/// ```text
/// format = poolside-shimmer3-calibration/1   # required, first setting
/// device = Shimmer3-5E3F                     # optional, free text
/// ln_accel_chip = kxtc9_2050                 # optional: kxrb5_2042 (default) | kxtc9_2050
///
/// [gyro_500dps]
/// offset = 12 -3 5                # raw counts
/// sensitivity = 65.5 65.5 65.5    # counts per output unit (see below)
/// alignment = 0 -1 0  -1 0 0  0 0 -1   # 9 numbers, row-major; `,` and `;` also separate
/// ```
/// Sections: `accel_ln`, `accel_wr_{2g,4g,8g,16g}`, `gyro_{250,500,1000,2000}dps`,
/// `mag_{1p3,1p9,2p5,4p0,4p7,5p6,8p1}ga`; each needs all three keys. Sensitivity units:
/// accelerometers counts per m/s², gyro counts per °/s, magnetometer counts per gauss.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DeviceCalibration {
    pub device: Option<String>,
    pub ln_accel_chip: LnAccelChip,
    pub overrides: BTreeMap<CalSection, Calibration>,
}

#[derive(Default)]
struct PartialSection {
    offset: Option<[f64; 3]>,
    sensitivity: Option<[f64; 3]>,
    alignment: Option<[[f64; 3]; 3]>,
}

fn parse_numbers<const N: usize>(
    line: usize,
    key: &str,
    value: &str,
) -> Result<[f64; N], CalibrationFileError> {
    let texts: Vec<&str> = value
        .split(|c: char| c.is_whitespace() || c == ',' || c == ';')
        .filter(|t| !t.is_empty())
        .collect();
    if texts.len() != N {
        return Err(CalibrationFileError::WrongCount {
            line,
            key: key.to_string(),
            expected: N,
            found: texts.len(),
        });
    }
    let mut out = [0.0; N];
    for (o, t) in out.iter_mut().zip(texts) {
        *o = t
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| CalibrationFileError::BadNumber {
                line,
                text: t.to_string(),
            })?;
    }
    Ok(out)
}

fn finish_section(
    section: CalSection,
    part: PartialSection,
) -> Result<Calibration, CalibrationFileError> {
    let missing = |key| CalibrationFileError::MissingKey {
        section: section.name(),
        key,
    };
    let cal = Calibration {
        offset: part.offset.ok_or_else(|| missing("offset"))?,
        sensitivity: part.sensitivity.ok_or_else(|| missing("sensitivity"))?,
        alignment: part.alignment.ok_or_else(|| missing("alignment"))?,
    };
    cal.validate()
        .map_err(|source| CalibrationFileError::Invalid {
            section: section.name(),
            source,
        })?;
    Ok(cal)
}

impl DeviceCalibration {
    pub fn parse(text: &str) -> Result<Self, CalibrationFileError> {
        use CalibrationFileError as E;
        let mut out = DeviceCalibration::default();
        let mut saw_format = false;
        let mut top_keys: Vec<String> = Vec::new();
        let mut current: Option<(CalSection, PartialSection)> = None;

        for (i, raw_line) in text.lines().enumerate() {
            let line = i + 1;
            let content = raw_line.split('#').next().unwrap_or("").trim();
            if content.is_empty() {
                continue;
            }
            if let Some(rest) = content.strip_prefix('[') {
                if !saw_format {
                    return Err(E::MissingFormat { line });
                }
                let name = rest.strip_suffix(']').ok_or(E::Syntax { line })?.trim();
                let section = CalSection::from_name(name).ok_or_else(|| E::UnknownSection {
                    line,
                    name: name.to_string(),
                })?;
                if out.overrides.contains_key(&section)
                    || current.as_ref().is_some_and(|(s, _)| *s == section)
                {
                    return Err(E::DuplicateSection {
                        line,
                        name: name.to_string(),
                    });
                }
                if let Some((s, part)) = current.take() {
                    out.overrides.insert(s, finish_section(s, part)?);
                }
                current = Some((section, PartialSection::default()));
                continue;
            }
            let (key, value) = content.split_once('=').ok_or(E::Syntax { line })?;
            let (key, value) = (key.trim(), value.trim());
            if key.is_empty() {
                return Err(E::Syntax { line });
            }
            if !saw_format {
                if key != "format" {
                    return Err(E::MissingFormat { line });
                }
                if value != CALIBRATION_FORMAT_ID {
                    return Err(E::UnsupportedFormat {
                        line,
                        found: value.to_string(),
                    });
                }
                saw_format = true;
                top_keys.push(key.to_string());
                continue;
            }
            let duplicate = || E::DuplicateKey {
                line,
                key: key.to_string(),
            };
            match current.as_mut() {
                None => {
                    if top_keys.iter().any(|k| k == key) {
                        return Err(duplicate());
                    }
                    match key {
                        "device" => out.device = Some(value.to_string()),
                        "ln_accel_chip" => {
                            out.ln_accel_chip =
                                LnAccelChip::from_name(value).ok_or_else(|| E::UnknownChip {
                                    line,
                                    value: value.to_string(),
                                })?
                        }
                        _ => {
                            return Err(E::UnknownKey {
                                line,
                                key: key.to_string(),
                            });
                        }
                    }
                    top_keys.push(key.to_string());
                }
                Some((_, part)) => match key {
                    "offset" if part.offset.is_some() => return Err(duplicate()),
                    "offset" => part.offset = Some(parse_numbers::<3>(line, key, value)?),
                    "sensitivity" if part.sensitivity.is_some() => return Err(duplicate()),
                    "sensitivity" => part.sensitivity = Some(parse_numbers::<3>(line, key, value)?),
                    "alignment" if part.alignment.is_some() => return Err(duplicate()),
                    "alignment" => {
                        let m = parse_numbers::<9>(line, key, value)?;
                        part.alignment =
                            Some([[m[0], m[1], m[2]], [m[3], m[4], m[5]], [m[6], m[7], m[8]]]);
                    }
                    _ => {
                        return Err(E::UnknownKey {
                            line,
                            key: key.to_string(),
                        });
                    }
                },
            }
        }
        if !saw_format {
            return Err(E::Empty);
        }
        if let Some((s, part)) = current.take() {
            out.overrides.insert(s, finish_section(s, part)?);
        }
        Ok(out)
    }

    /// The file text [`DeviceCalibration::parse`] reads back to an equal value.
    pub fn to_text(&self) -> String {
        let mut s = format!("format = {CALIBRATION_FORMAT_ID}\n");
        if let Some(d) = &self.device {
            // Keep it one line and comment-free so it parses back.
            let d: String = d
                .chars()
                .map(|c| if c.is_control() || c == '#' { ' ' } else { c })
                .collect();
            let _ = writeln!(s, "device = {}", d.trim());
        }
        let _ = writeln!(s, "ln_accel_chip = {}", self.ln_accel_chip.name());
        let join = |v: &[f64]| {
            v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(" ")
        };
        for (section, cal) in &self.overrides {
            let _ = writeln!(s, "\n[{}]", section.name());
            let _ = writeln!(s, "offset = {}", join(&cal.offset));
            let _ = writeln!(s, "sensitivity = {}", join(&cal.sensitivity));
            let rows: Vec<String> = cal.alignment.iter().map(|r| join(r)).collect();
            let _ = writeln!(s, "alignment = {}", rows.join("; "));
        }
        s
    }

    /// The file's calibration for a section, else the Shimmer3 default.
    pub fn get(&self, section: CalSection) -> Calibration {
        self.overrides
            .get(&section)
            .copied()
            .unwrap_or_else(|| section.default_calibration(self.ln_accel_chip))
    }

    /// Calibrations for the ranges a device reports in its inquiry.
    pub fn select(&self, ranges: &SensorRanges) -> ActiveCalibration {
        ActiveCalibration {
            accel_ln: self.get(CalSection::AccelLn),
            accel_wr: self.get(CalSection::AccelWr(ranges.accel_wr)),
            gyro: self.get(CalSection::Gyro(ranges.gyro)),
            mag: ranges.mag.map(|g| self.get(CalSection::Mag(g))),
        }
    }
}

/// One sample converted to physical units; `None` where the channels are not streamed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KinematicSample {
    pub accel_ln_m_s2: Option<[f64; 3]>,
    pub accel_wr_m_s2: Option<[f64; 3]>,
    pub gyro_rad_s: Option<[f64; 3]>,
    /// Gauss (× [`GAUSS_TO_MICROTESLA`] for µT).
    pub mag_gauss: Option<[f64; 3]>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveCalibration {
    pub accel_ln: Calibration,
    pub accel_wr: Calibration,
    pub gyro: Calibration,
    pub mag: Option<Calibration>,
}

impl ActiveCalibration {
    /// Axes are picked by channel id, so wire order (e.g. mag X,Z,Y) doesn't matter.
    pub fn convert(&self, packet: &DataPacket, channels: &[ChannelId]) -> KinematicSample {
        use ChannelId::*;
        let tri = |ids| packet.triplet(channels, ids);
        KinematicSample {
            accel_ln_m_s2: tri([AccelLnX, AccelLnY, AccelLnZ]).map(|u| self.accel_ln.apply(u)),
            accel_wr_m_s2: tri([AccelWrX, AccelWrY, AccelWrZ]).map(|u| self.accel_wr.apply(u)),
            gyro_rad_s: tri([GyroX, GyroY, GyroZ])
                .map(|u| self.gyro.apply(u).map(|dps| dps * DEG_TO_RAD)),
            mag_gauss: match self.mag {
                Some(cal) => tri([MagX, MagY, MagZ]).map(|u| cal.apply(u)),
                None => None,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::ref_channels;
    use super::*;
    use crate::protocol::shimmer::{DataPacket, InquiryInfo};

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    #[test]
    fn default_calibrations_hand_computed() {
        // LN accel: +83 counts on device x is +1 m/s² there; R maps x to -y.
        let ln = Calibration::default_accel_ln(LnAccelChip::Kxrb52042);
        assert!(close(
            ln.apply([2047.0 + 83.0, 2047.0, 2047.0]),
            [0.0, -1.0, 0.0]
        ));
        assert!(close(
            ln.apply([2047.0, 2047.0, 2047.0 - 8.0 * 83.0]),
            [0.0, 0.0, 8.0]
        ));
        let ln2 = Calibration::default_accel_ln(LnAccelChip::Kxtc92050);
        assert!(close(
            ln2.apply([2253.0, 2253.0 + 92.0, 2253.0]),
            [-1.0, 0.0, 0.0]
        ));
        // WR accel ±4 g: 815 counts per m/s², R = diag(-1, 1, -1).
        let wr = Calibration::default_accel_wr(AccelWrRange::G4);
        assert!(close(wr.apply([815.0, 1630.0, -8150.0]), [-1.0, 2.0, 10.0]));
        assert_eq!(
            Calibration::default_accel_wr(AccelWrRange::G16).sensitivity,
            [135.0; 3]
        );
        // Gyro 500 °/s: 65.5 counts per °/s; 655 counts on x = 10 °/s on -y.
        let gyro = Calibration::default_gyro(GyroRange::Dps500);
        let dps = gyro.apply([655.0, 0.0, 0.0]);
        assert!(close(dps, [0.0, -10.0, 0.0]));
        assert!((dps[1] * DEG_TO_RAD - (-0.174_532_925_199_432_95)).abs() < 1e-12);
        // Mag 1.3 Ga: Z has its own gain (980 counts per gauss).
        let mag = Calibration::default_mag(MagGain::Ga1p3);
        assert!(close(mag.apply([1100.0, 2200.0, 980.0]), [-1.0, 2.0, -1.0]));
        assert_eq!(
            Calibration::default_mag(MagGain::Ga8p1).sensitivity,
            [230.0, 230.0, 205.0]
        );
    }

    #[test]
    fn calibration_with_non_orthogonal_alignment() {
        let cal = Calibration {
            offset: [10.0, 20.0, 30.0],
            sensitivity: [2.0, 4.0, 5.0],
            alignment: [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        };
        // (u - b) / s = (1, 1, 1); R⁻¹ = [[1, -0.1, 0], [0, 1, 0], [0, 0, 1]].
        assert!(close(cal.apply([12.0, 24.0, 35.0]), [0.9, 1.0, 1.0]));
        // A full 3×3 check: R = [[2,1,0],[1,3,1],[0,1,4]], det = 18.
        let cal = Calibration {
            offset: [0.0; 3],
            sensitivity: [1.0; 3],
            alignment: [[2.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 4.0]],
        };
        // R · (1, 2, 3) = (4, 10, 14), so R⁻¹ (4, 10, 14) = (1, 2, 3).
        assert!(close(cal.apply([4.0, 10.0, 14.0]), [1.0, 2.0, 3.0]));
        let singular = Calibration {
            alignment: [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]],
            ..cal
        };
        assert_eq!(
            singular.validate(),
            Err(CalibrationError::SingularAlignment)
        );
        assert!(singular.apply([1.0; 3]).iter().all(|v| v.is_nan()));
    }

    #[test]
    fn sensor_ranges_from_config_bytes() {
        // WR ±8 g (code 2 in bits 3:2), gyro 2000 °/s (3), mag 4.7 Ga (5 in bits 7:5).
        let cfg = [0b1010_1001, 0xAA, (5 << 5) | 0b1_1100 | 3, 0x55];
        let r = SensorRanges::from_config_bytes(&cfg);
        assert_eq!(r.accel_wr, AccelWrRange::G8);
        assert_eq!(r.gyro, GyroRange::Dps2000);
        assert_eq!(r.mag, Some(MagGain::Ga4p7));
        let mut cfg2 = cfg;
        cfg2[0] &= !0x0C;
        cfg2[2] &= !0xE3;
        r.write_config_bytes(&mut cfg2);
        assert_eq!(cfg2, cfg);
        assert_eq!(SensorRanges::from_config_bytes(&[0; 4]).mag, None);
    }

    const GOOD_FILE: &str = "\
# Shimmer3 5E3F, calibrated 2024-05-01
format = poolside-shimmer3-calibration/1
device = Shimmer3-5E3F   # on the left wrist
ln_accel_chip = kxtc9_2050

[gyro_500dps]
offset = 12 -3 5
sensitivity = 65.1, 65.7, 65.4
alignment = 0 -1 0; -1 0 0; 0 0.02 -1

[mag_1p3ga]
offset = -40 15.5 3
sensitivity = 1090 1105 975
alignment = -1 0 0  0 1 0  0 0 -1
";

    #[test]
    fn calibration_file_parses_and_round_trips() {
        let dc = DeviceCalibration::parse(GOOD_FILE).unwrap();
        assert_eq!(dc.device.as_deref(), Some("Shimmer3-5E3F"));
        assert_eq!(dc.ln_accel_chip, LnAccelChip::Kxtc92050);
        assert_eq!(dc.overrides.len(), 2);
        let g = dc.get(CalSection::Gyro(GyroRange::Dps500));
        assert_eq!(g.offset, [12.0, -3.0, 5.0]);
        assert_eq!(g.sensitivity, [65.1, 65.7, 65.4]);
        assert_eq!(g.alignment[2], [0.0, 0.02, -1.0]);
        // Sections not in the file fall back to defaults (with the file's chip).
        assert_eq!(
            dc.get(CalSection::AccelLn),
            Calibration::default_accel_ln(LnAccelChip::Kxtc92050)
        );
        assert_eq!(
            dc.get(CalSection::Gyro(GyroRange::Dps250)),
            Calibration::default_gyro(GyroRange::Dps250)
        );
        let text = dc.to_text();
        assert_eq!(DeviceCalibration::parse(&text).unwrap(), dc);
        // Every section name parses back.
        for s in CalSection::all() {
            assert_eq!(CalSection::from_name(&s.name()), Some(s));
        }
        assert_eq!(CalSection::all().count(), 16);
        // Minimal file.
        let min = DeviceCalibration::parse("format = poolside-shimmer3-calibration/1\n").unwrap();
        assert_eq!(min, DeviceCalibration::default());
    }

    #[test]
    fn malformed_calibration_files() {
        use CalibrationFileError as E;
        let f = |body: &str| {
            DeviceCalibration::parse(&format!("format = {CALIBRATION_FORMAT_ID}\n{body}"))
        };
        let sec = "[accel_ln]\n";
        let full = "offset = 1 2 3\nsensitivity = 1 1 1\nalignment = 1 0 0 0 1 0 0 0 1\n";
        assert!(f(&format!("{sec}{full}")).is_ok());

        assert_eq!(DeviceCalibration::parse(""), Err(E::Empty));
        assert_eq!(
            DeviceCalibration::parse("# only a comment\n\n"),
            Err(E::Empty)
        );
        assert_eq!(
            DeviceCalibration::parse("device = x\n"),
            Err(E::MissingFormat { line: 1 })
        );
        assert_eq!(
            DeviceCalibration::parse("[accel_ln]\n"),
            Err(E::MissingFormat { line: 1 })
        );
        assert_eq!(
            DeviceCalibration::parse("format = something-else/2"),
            Err(E::UnsupportedFormat {
                line: 1,
                found: "something-else/2".into()
            })
        );
        assert_eq!(f("just words"), Err(E::Syntax { line: 2 }));
        assert_eq!(f("= 3"), Err(E::Syntax { line: 2 }));
        assert_eq!(f("[accel_ln\n"), Err(E::Syntax { line: 2 }));
        assert_eq!(
            f("[gyro_300dps]\n"),
            Err(E::UnknownSection {
                line: 2,
                name: "gyro_300dps".into()
            })
        );
        assert_eq!(
            f(&format!("{sec}{full}{sec}")),
            Err(E::DuplicateSection {
                line: 6,
                name: "accel_ln".into()
            })
        );
        assert_eq!(
            f("colour = blue"),
            Err(E::UnknownKey {
                line: 2,
                key: "colour".into()
            })
        );
        assert_eq!(
            f(&format!("{sec}offsett = 1 2 3")),
            Err(E::UnknownKey {
                line: 3,
                key: "offsett".into()
            })
        );
        assert_eq!(
            f("device = a\ndevice = b"),
            Err(E::DuplicateKey {
                line: 3,
                key: "device".into()
            })
        );
        assert_eq!(
            f(&format!("format = {CALIBRATION_FORMAT_ID}")),
            Err(E::DuplicateKey {
                line: 2,
                key: "format".into()
            })
        );
        assert_eq!(
            f(&format!("{sec}offset = 1 2 3\noffset = 1 2 3")),
            Err(E::DuplicateKey {
                line: 4,
                key: "offset".into()
            })
        );
        assert_eq!(
            f(&format!("{sec}offset = 1 2")),
            Err(E::WrongCount {
                line: 3,
                key: "offset".into(),
                expected: 3,
                found: 2
            })
        );
        assert_eq!(
            f(&format!("{sec}alignment = 1 0 0 0 1 0 0 0")),
            Err(E::WrongCount {
                line: 3,
                key: "alignment".into(),
                expected: 9,
                found: 8
            })
        );
        assert_eq!(
            f(&format!("{sec}offset = 1 two 3")),
            Err(E::BadNumber {
                line: 3,
                text: "two".into()
            })
        );
        assert_eq!(
            f(&format!("{sec}offset = 1 inf 3")),
            Err(E::BadNumber {
                line: 3,
                text: "inf".into()
            })
        );
        assert_eq!(
            f("ln_accel_chip = adxl345"),
            Err(E::UnknownChip {
                line: 2,
                value: "adxl345".into()
            })
        );
        assert_eq!(
            f(&format!("{sec}offset = 1 2 3\nsensitivity = 1 1 1\n")),
            Err(E::MissingKey {
                section: "accel_ln".into(),
                key: "alignment"
            })
        );
        // Missing key detected when the next section starts, too.
        assert_eq!(
            f(&format!("{sec}offset = 1 2 3\n[gyro_250dps]\n")),
            Err(E::MissingKey {
                section: "accel_ln".into(),
                key: "sensitivity"
            })
        );
        assert_eq!(
            f(&format!(
                "{sec}offset = 1 2 3\nsensitivity = 1 0 1\nalignment = 1 0 0 0 1 0 0 0 1\n"
            )),
            Err(E::Invalid {
                section: "accel_ln".into(),
                source: CalibrationError::ZeroSensitivity { axis: 1 }
            })
        );
        assert_eq!(
            f(&format!(
                "{sec}offset = 1 2 3\nsensitivity = 1 1 1\nalignment = 1 0 0 1 0 0 0 0 1\n"
            )),
            Err(E::Invalid {
                section: "accel_ln".into(),
                source: CalibrationError::SingularAlignment
            })
        );
        // Messages name the line.
        let msg = f(&format!("{sec}offset = 1 2")).unwrap_err().to_string();
        assert!(msg.contains("line 3") && msg.contains("offset"), "{msg}");
    }

    #[test]
    fn active_calibration_converts_a_packet() {
        let mut dc = DeviceCalibration::default();
        dc.overrides.insert(
            CalSection::Gyro(GyroRange::Dps2000),
            Calibration {
                offset: [10.0, 0.0, 0.0],
                ..Calibration::default_gyro(GyroRange::Dps2000)
            },
        );
        let mut cfg = [0u8; 4];
        SensorRanges {
            accel_wr: AccelWrRange::G2,
            gyro: GyroRange::Dps2000,
            mag: Some(MagGain::Ga1p9),
        }
        .write_config_bytes(&mut cfg);
        let info = InquiryInfo {
            sampling_ticks: 64,
            rate_hz: 512.0,
            config_bytes: cfg,
            channels: ref_channels(),
            buffer_size: 1,
        };
        let active = dc.select(&info.sensor_ranges());
        // accel (2047+83, 2047, 2047), gyro x = 10 + 16.4*90, mag z = 760 (1 G at 1.9 Ga)
        let packet = DataPacket {
            timestamp_ticks: 0,
            raw: vec![2130, 2047, 2047, 10 + 1476, 0, 0, 0, 0, 760],
        };
        let s = active.convert(&packet, &info.channels);
        assert!(close(s.accel_ln_m_s2.unwrap(), [0.0, -1.0, 0.0]));
        let g = s.gyro_rad_s.unwrap();
        assert!(close(g, [0.0, -std::f64::consts::FRAC_PI_2, 0.0]), "{g:?}");
        assert!(close(s.mag_gauss.unwrap(), [0.0, 0.0, -1.0]));
        assert_eq!(s.accel_wr_m_s2, None);
        assert_eq!(s.mag_gauss.unwrap()[2] * GAUSS_TO_MICROTESLA, -100.0);
    }
}
