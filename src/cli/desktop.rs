//! `poolside desktop-entry`: the launcher entry and icon of the desktop
//! (freedesktop.org menus), installed for the user under $XDG_DATA_HOME.

use std::path::{Path, PathBuf};

const ENTRY: &str = include_str!("../../packaging/poolside.desktop");
const ICON_SVG: &[u8] = include_bytes!("../../packaging/poolside.svg");
const ICON_PNG: &[u8] = include_bytes!("../../packaging/poolside.png");

/// $XDG_DATA_HOME, or ~/.local/share when it is unset or not absolute (as
/// the XDG base directory specification says).
pub fn data_home() -> Result<PathBuf, String> {
    if let Some(d) = std::env::var_os("XDG_DATA_HOME").map(PathBuf::from)
        && d.is_absolute()
    {
        return Ok(d);
    }
    match std::env::var_os("HOME") {
        Some(h) if !h.is_empty() => Ok(PathBuf::from(h).join(".local/share")),
        _ => Err("neither XDG_DATA_HOME nor HOME is set: nowhere to install".into()),
    }
}

/// The entry with `Exec` naming `exe`, so that the menu finds poolside even
/// when ~/.cargo/bin is not on the desktop session's PATH.
pub fn entry_for(exe: &Path) -> String {
    // Desktop Entry quoting: inside double quotes, `"`, `` ` ``, `$` and `\`
    // take a backslash.
    let mut quoted = String::from("\"");
    for c in exe.to_string_lossy().chars() {
        if matches!(c, '"' | '`' | '$' | '\\') {
            quoted.push('\\');
        }
        quoted.push(c);
    }
    quoted.push('"');
    ENTRY
        .lines()
        .map(|l| {
            if l.starts_with("Exec=") {
                format!("Exec={quoted}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

/// Where each file goes under `data_home`.
fn targets(data_home: &Path) -> [PathBuf; 3] {
    [
        data_home.join("applications/poolside.desktop"),
        data_home.join("icons/hicolor/scalable/apps/poolside.svg"),
        data_home.join("icons/hicolor/256x256/apps/poolside.png"),
    ]
}

/// Writes the entry and the icons; returns the files written.
pub fn install(data_home: &Path, exe: &Path) -> Result<Vec<PathBuf>, String> {
    let files = targets(data_home);
    let entry = entry_for(exe);
    for (path, bytes) in files.iter().zip([entry.as_bytes(), ICON_SVG, ICON_PNG]) {
        let dir = path.parent().unwrap_or(data_home);
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        std::fs::write(path, bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(files.to_vec())
}

/// Removes what [`install`] wrote; returns the files removed.
pub fn uninstall(data_home: &Path) -> Result<Vec<PathBuf>, String> {
    let mut removed = Vec::new();
    for path in targets(data_home) {
        match std::fs::remove_file(&path) {
            Ok(()) => removed.push(path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(format!("cannot remove {}: {e}", path.display())),
        }
    }
    Ok(removed)
}

/// The command: print the entry, or install or remove it for the user.
pub fn run(install_it: bool, uninstall_it: bool) -> Result<(), String> {
    let exe =
        std::env::current_exe().map_err(|e| format!("cannot tell where this poolside is: {e}"))?;
    if uninstall_it {
        let removed = uninstall(&data_home()?)?;
        if removed.is_empty() {
            println!("no desktop entry was installed");
        }
        for p in removed {
            println!("removed {}", p.display());
        }
    } else if install_it {
        for p in install(&data_home()?, &exe)? {
            println!("wrote {}", p.display());
        }
        println!(
            "poolside is in the desktop's applications menu (a new session may be needed to see it)"
        );
    } else {
        print!("{}", entry_for(&exe));
    }
    Ok(())
}
