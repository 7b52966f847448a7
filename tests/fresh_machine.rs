//! What a fresh machine needs to run poolside like other desktop software:
//! the desktop entry and icon installed under a temporary $XDG_DATA_HOME,
//! the window icon, and the real camera's plain-words errors where there is
//! no camera (the V4L2 layouts are checked in `acquisition::camera::v4l2`).

mod common;

use std::path::Path;
use std::process::Command;

fn poolside_with_data_home(data_home: &Path, args: &[&str]) -> (bool, String, String) {
    let out = Command::new(common::bin())
        .args(args)
        .env("XDG_DATA_HOME", data_home)
        .output()
        .expect("run poolside");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn desktop_entry_installs_for_the_user_and_uninstalls() {
    let data = common::scratch("xdg-data");
    let (ok, stdout, stderr) = poolside_with_data_home(&data, &["desktop-entry", "--install"]);
    assert!(ok, "{stdout}{stderr}");

    let entry_path = data.join("applications/poolside.desktop");
    let entry = std::fs::read_to_string(&entry_path).unwrap();
    let field = |k: &str| {
        entry
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{k}=")))
            .unwrap_or_else(|| panic!("no {k}= in\n{entry}"))
            .to_string()
    };
    assert_eq!(entry.lines().next(), Some("[Desktop Entry]"));
    assert_eq!(field("Type"), "Application");
    assert_eq!(field("Icon"), "poolside");
    assert_eq!(field("Terminal"), "false");
    // Exec names this very binary, quoted, so the menu finds it off PATH.
    let exe = std::fs::canonicalize(common::bin()).unwrap();
    assert_eq!(field("Exec"), format!("\"{}\"", exe.display()));

    // The icons are the packaging files, the PNG a 256×256 image.
    let svg = data.join("icons/hicolor/scalable/apps/poolside.svg");
    let png = data.join("icons/hicolor/256x256/apps/poolside.png");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("packaging");
    assert_eq!(
        std::fs::read(&svg).unwrap(),
        std::fs::read(root.join("poolside.svg")).unwrap()
    );
    let png_bytes = std::fs::read(&png).unwrap();
    assert_eq!(png_bytes, std::fs::read(root.join("poolside.png")).unwrap());
    let icon = eframe::icon_data::from_png_bytes(&png_bytes).unwrap();
    assert_eq!((icon.width, icon.height), (256, 256));
    for p in [&entry_path, &svg, &png] {
        assert!(stdout.contains(&p.display().to_string()), "{stdout}");
    }

    // Without --install it only prints the entry.
    let (ok, printed, _) = poolside_with_data_home(&data, &["desktop-entry"]);
    assert!(ok);
    assert_eq!(printed, entry);

    let (ok, stdout, stderr) = poolside_with_data_home(&data, &["desktop-entry", "--uninstall"]);
    assert!(ok, "{stdout}{stderr}");
    for p in [&entry_path, &svg, &png] {
        assert!(!p.exists(), "{} left behind", p.display());
    }
    let _ = std::fs::remove_dir_all(&data);
}

#[test]
fn desktop_entry_quotes_a_path_with_spaces_and_dollars() {
    let e = poolside::cli::desktop::entry_for(Path::new("/opt/my tools/$x/poolside"));
    assert!(
        e.lines()
            .any(|l| l == r#"Exec="/opt/my tools/\$x/poolside""#),
        "{e}"
    );
}

/// The window icon decodes (an undecodable one would fall back to the
/// platform's default silently) and is the swimmer, not a blank square:
/// its corner is transparent (the rounded tile), its centre opaque.
#[test]
fn window_icon_is_the_packaged_picture() {
    let icon = poolside::ui::window_icon();
    assert_eq!((icon.width, icon.height), (256, 256));
    let alpha = |x: usize, y: usize| icon.rgba[(y * 256 + x) * 4 + 3];
    assert_eq!(alpha(1, 1), 0);
    assert_eq!(alpha(128, 128), 255);
    let distinct: std::collections::BTreeSet<_> = icon.rgba.chunks(4).collect();
    assert!(distinct.len() > 50, "{} colours", distinct.len());
}

/// No /dev/video99: the capture thread reports why in plain words and
/// ends; nothing panics.
#[cfg(target_os = "linux")]
#[test]
fn a_missing_camera_is_a_failed_event_in_plain_words() {
    use poolside::acquisition::camera::{CameraEvent, CameraReader, DeviceCameraConfig};
    let (tx, rx) = crossbeam_channel::bounded(8);
    let cfg = DeviceCameraConfig {
        index: 99,
        ..Default::default()
    };
    let reader = CameraReader::device(cfg, poolside::clock::SessionClock::start(), tx).unwrap();
    let ev = rx.recv_timeout(std::time::Duration::from_secs(10)).unwrap();
    let stats = reader.stop();
    match ev {
        CameraEvent::Failed { message, .. } => assert!(
            message.starts_with("no camera 99: cannot open /dev/video99: No such file"),
            "{message}"
        ),
        other => panic!("{other:?}"),
    }
    assert_eq!(stats.frames, 0);
}

/// `poolside cameras` lists what /dev/video* offers (none on a build
/// machine) and exits cleanly either way.
#[test]
fn cameras_lists_without_failing() {
    let (stdout, _) = common::ok(&["cameras"]);
    assert!(
        stdout.starts_with("no cameras found") || stdout.starts_with('0') || stdout.contains(": "),
        "{stdout}"
    );
}
