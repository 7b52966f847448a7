//! Text from outside the program (files, devices, what an operator typed)
//! made safe to print: it must not drive the terminal it is shown on.

/// `text` with every control character but the newline shown as an escape
/// (`\x1b`, `\u{9b}`), so that printing it cannot drive a terminal.
pub fn terminal_safe(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        if c == '\n' || !c.is_control() {
            s.push(c);
        } else if (c as u32) < 0x80 {
            s.push_str(&format!("\\x{:02x}", c as u32));
        } else {
            s.push_str(&format!("\\u{{{:x}}}", c as u32));
        }
    }
    s
}

/// At most `max` characters of `text` (`…` where it was cut), made safe as
/// [`terminal_safe`]: what a message quotes of a damaged line (a NUL
/// block, an ESC sequence).
pub fn excerpt(text: &str, max: usize) -> String {
    let cut: String = text.chars().take(max).collect();
    let more = text.chars().nth(max).is_some();
    let mut s = terminal_safe(&cut.replace('\n', "\\n"));
    if more {
        s.push('…');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_characters_are_shown_not_obeyed() {
        assert_eq!(terminal_safe("a\u{1b}[2J\u{0}b\n"), "a\\x1b[2J\\x00b\n");
        assert_eq!(terminal_safe("\u{9b}"), "\\u{9b}");
        assert_eq!(excerpt("12\u{0}45", 3), "12\\x00…");
        assert_eq!(excerpt("ab\ncd", 10), "ab\\ncd");
        assert_eq!(excerpt("short", 10), "short");
    }
}
