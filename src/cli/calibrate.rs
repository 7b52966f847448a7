//! `poolside calibrate`: the force blocks' gains from a hung weight, with
//! the operator at the terminal (or the simulated box's world moved).

use super::CalibrateArgs;
use crate::acquisition::daq::DaqReaderConfig;
use crate::acquisition::units::DaqUnits;
use crate::clock::SessionClock;
use crate::demo::Demo;
use crate::run::store::{CalibrationRef, SessionDir};
use crate::station::controller::{CalibrationStep, RunController};
use crate::station::recorder::Station;
use std::io::BufRead;
use std::time::Duration;

pub(super) fn calibrate(a: &CalibrateArgs) -> Result<(), String> {
    let session = SessionDir::open_or_create(&a.session).map_err(|e| e.to_string())?;
    let sim = if a.simulate {
        Some(Demo::spawn_for_calibration(a.seed)?)
    } else {
        None
    };
    let port = match &sim {
        Some(s) => s.daq_port().to_path_buf(),
        None => a
            .daq
            .clone()
            .ok_or("no DAQ port: give --daq PORT or --simulate")?,
    };
    let clock = SessionClock::start();
    let reader = DaqReaderConfig {
        port,
        ..Default::default()
    };
    let station =
        Station::start(clock, reader, DaqUnits::default()).map_err(|e| format!("DAQ: {e}"))?;
    let mut ctl = RunController::new(
        station,
        session,
        CalibrationRef {
            id: "nominal".into(),
            source: "nominal".into(),
            nominal: true,
        },
    );
    let verify_hung = a.verify_true_mass.unwrap_or(a.mass);
    let stdin = std::io::stdin();
    let mut operator = |step: CalibrationStep| -> Result<(), String> {
        eprintln!("{}", step.instruction(a.mass));
        if let Some(s) = &sim {
            s.load_for(step, a.mass, verify_hung);
            // Let the load settle into the stream.
            std::thread::sleep(Duration::from_millis(100));
        } else {
            eprintln!("  press Enter when done");
            let mut line = String::new();
            stdin
                .lock()
                .read_line(&mut line)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    };
    let out = ctl
        .calibrate(a.mass, a.record_s, &mut operator)
        .map_err(|e| e.to_string())?;
    for (k, b) in out.calibration.blocks.iter().enumerate() {
        println!(
            "block {}: gain {:.3} counts/N, offset {:.1} counts, noise {:.1} counts ({} samples)",
            k + 1,
            b.gain_counts_per_n,
            b.offset_counts,
            b.noise_counts,
            b.samples
        );
    }
    println!("{}", out.verification.message());
    match out.saved_to {
        Some(p) => {
            println!("{}", p.display());
            Ok(())
        }
        None => Err("calibration rejected: not saved; repeat the procedure".into()),
    }
}
