//! `poolside export-clip RUN`: the clip from in to out with the velocity
//! and cursor burned in (`video::clip`), as the feedback screen exports it.

use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ExportClipArgs {
    pub run_dir: PathBuf,
    /// In point, seconds from the run's start (default: the run's saved
    /// in point, else the video's start).
    #[arg(long = "in", allow_negative_numbers = true)]
    pub in_s: Option<f64>,
    /// Out point, seconds from the run's start (default: the saved out
    /// point, else the video's end).
    #[arg(long = "out", allow_negative_numbers = true)]
    pub out_s: Option<f64>,
    /// Folder for the clip.
    #[arg(long, default_value = ".")]
    pub to: PathBuf,
    /// An H.264 MP4 as well, through ffmpeg.
    #[arg(long)]
    pub mp4: bool,
}

pub fn export_clip(a: &ExportClipArgs) -> Result<(), String> {
    use crate::run::annotations::Annotations;
    let meta = crate::run::store::RunMeta::load(&a.run_dir).map_err(|e| e.to_string())?;
    let saved = Annotations::read(&a.run_dir).map_err(|e| e.to_string())?;
    let spec = crate::video::clip::ClipSpec::new(
        a.in_s.or(saved.in_s).unwrap_or(f64::NEG_INFINITY),
        a.out_s.or(saved.out_s).unwrap_or(f64::INFINITY),
    );
    // Unset ends take the whole video: any finite bound past it will do.
    let spec = crate::video::clip::ClipSpec {
        in_s: if spec.in_s.is_finite() {
            spec.in_s
        } else {
            -1e9
        },
        out_s: if spec.out_s.is_finite() {
            spec.out_s
        } else {
            1e9
        },
        ..spec
    };
    let (clip, mp4) = crate::video::clip::export(&a.run_dir, &meta.run_id, &a.to, &spec, a.mp4)
        .map_err(|e| e.to_string())?;
    println!(
        "{} frames ({}–{}), {:.3}–{:.3} s from the run's start",
        clip.frames, clip.source_frames.0, clip.source_frames.1, clip.first_s, clip.last_s
    );
    println!("{}", clip.avi.display());
    println!("{}", clip.frames_csv.display());
    if let Some(p) = mp4 {
        println!("{}", p.display());
    }
    Ok(())
}
