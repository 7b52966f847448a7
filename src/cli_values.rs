//! Parsers for numeric command-line options: every value is finite and
//! within a stated range, so that no option can panic, hang or ask for
//! unbounded memory (a NaN duration, a 1e308 s zero period, a 65535×65535
//! camera). Each returns a message naming the range; clap adds the option.

fn number(s: &str) -> Result<f64, String> {
    let x: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a number"))?;
    if !x.is_finite() {
        return Err(format!("{s} is not a finite number"));
    }
    Ok(x)
}

fn within(s: &str, lo: f64, hi: f64, unit: &str) -> Result<f64, String> {
    let x = number(s)?;
    if x < lo || x > hi {
        return Err(format!("{x} is outside {lo}–{hi}{unit}"));
    }
    Ok(x)
}

fn positive_up_to(s: &str, hi: f64, unit: &str) -> Result<f64, String> {
    let x = number(s)?;
    if !(x > 0.0 && x <= hi) {
        return Err(format!("{x} must be above 0 and at most {hi}{unit}"));
    }
    Ok(x)
}

/// A recording or benchmark length: above 0, at most 24 h.
pub fn duration_s(s: &str) -> Result<f64, String> {
    positive_up_to(s, 86_400.0, " s")
}

/// A soak's length: above 0, at most a day, minutes.
pub fn soak_minutes(s: &str) -> Result<f64, String> {
    positive_up_to(s, 1440.0, " min")
}

/// A soak's warm-up: 0 to 10 hours, minutes.
pub fn soak_warmup_minutes(s: &str) -> Result<f64, String> {
    within(s, 0.0, 600.0, " min")
}

/// A quiet period before a run (zero levels): 0–60 s.
pub fn settle_s(s: &str) -> Result<f64, String> {
    within(s, 0.0, 60.0, " s")
}

/// A calibration's recording: above 0, at most 10 minutes.
pub fn calibration_s(s: &str) -> Result<f64, String> {
    positive_up_to(s, 600.0, " s")
}

/// A share of bytes or frames: 0–1.
pub fn share(s: &str) -> Result<f64, String> {
    within(s, 0.0, 1.0, "")
}

/// A moment in a run for a simulated fault: 0–24 h.
pub fn fault_at_s(s: &str) -> Result<f64, String> {
    within(s, 0.0, 86_400.0, " s")
}

/// A device clock's offset from the host's: within ±1 day.
pub fn clock_offset_s(s: &str) -> Result<f64, String> {
    within(s, -86_400.0, 86_400.0, " s")
}

/// A crystal's drift: within ±1000 ppm (real ones are within ±100).
pub fn drift_ppm(s: &str) -> Result<f64, String> {
    within(s, -1000.0, 1000.0, " ppm")
}

/// A tow force: within ±2000 N.
pub fn force_n(s: &str) -> Result<f64, String> {
    within(s, -2000.0, 2000.0, " N")
}

/// A swimming or towing speed: 0–10 m/s.
pub fn speed_m_s(s: &str) -> Result<f64, String> {
    within(s, 0.0, 10.0, " m/s")
}

/// A camera's frame rate: above 0, at most 1000 fps.
pub fn fps(s: &str) -> Result<f64, String> {
    positive_up_to(s, 1000.0, " fps")
}

/// A frame's width or height: 16–4096 px (a frame of at most 48 MiB).
pub fn pixels(s: &str) -> Result<u32, String> {
    let x = within(s, 16.0, 4096.0, " px")?;
    if x.fract() != 0.0 {
        return Err(format!("{x} is not a whole number of pixels"));
    }
    Ok(x as u32)
}

/// A capture latency: 0–1000 ms.
pub fn latency_ms(s: &str) -> Result<f64, String> {
    within(s, 0.0, 1000.0, " ms")
}

/// Sensor noise of the synthetic camera: 0–64 grey levels.
pub fn noise(s: &str) -> Result<f64, String> {
    within(s, 0.0, 64.0, " grey levels")
}

/// A hung or true mass: above 0, at most 500 kg.
pub fn mass_kg(s: &str) -> Result<f64, String> {
    positive_up_to(s, 500.0, " kg")
}

/// A sampling rate: above 0, at most 100 kHz.
pub fn rate_hz(s: &str) -> Result<f64, String> {
    positive_up_to(s, 100_000.0, " Hz")
}

/// A count of kicks for a benchmark: above 0, at most 1000.
pub fn kicks(s: &str) -> Result<f64, String> {
    positive_up_to(s, 1000.0, " kicks")
}

/// The DAQ box's sample rate: 1–10 000 Hz (its firmware's range).
pub fn daq_rate_hz(s: &str) -> Result<u16, String> {
    let x = within(s, 1.0, 10_000.0, " Hz")?;
    if x.fract() != 0.0 {
        return Err(format!("{x} is not a whole number of hertz"));
    }
    Ok(x as u16)
}

/// Fuzz inputs per target: a whole number, 1 to 10^12.
pub fn fuzz_inputs(s: &str) -> Result<u64, String> {
    let x = within(s, 1.0, 1e12, " inputs")?;
    if x.fract() != 0.0 {
        return Err(format!("{x} is not a whole number of inputs"));
    }
    Ok(x as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hostile_values_are_refused_with_their_range() {
        for bad in ["NaN", "inf", "-inf", "1e308", "-1", "0", "x", ""] {
            assert!(duration_s(bad).is_err(), "{bad}");
        }
        assert_eq!(duration_s("20").unwrap(), 20.0);
        assert!(settle_s("1e9").is_err());
        assert_eq!(settle_s("0").unwrap(), 0.0);
        assert!(clock_offset_s("1e308").is_err());
        assert!(latency_ms("NaN").is_err());
        assert!(pixels("65535").is_err());
        assert!(pixels("640.5").is_err());
        assert_eq!(pixels("640").unwrap(), 640);
        assert!(share("1.5").is_err());
        for bad in ["NaN", "0", "-5", "1e13", "2.5", "x"] {
            assert!(fuzz_inputs(bad).is_err(), "{bad}");
        }
        assert_eq!(fuzz_inputs("1e7").unwrap(), 10_000_000);
        let m = duration_s("1e308").unwrap_err();
        assert!(m.contains("86400"), "{m}");
    }
}
