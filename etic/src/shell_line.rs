//! What the shell makes of a plant command's line (`etic run --plant-cmd`): the operators after
//! which the launcher's `exec COMMAND` would run nothing. By hand: `shell-words` splits a line
//! into words but knows no operators (it reads `a;b` as one word).

/// The first shell operator of `command`, outside quotes and substitutions, after which nothing
/// would run: the launcher runs `exec COMMAND`, so the shell becomes the first command (`a; b`,
/// `a && b`, `a || b` run `a` alone; `a | b` leaves the plant a grandchild). A `&` is not one: a
/// helper started in the background before the plant (`helper & exec plant`) runs.
pub fn unreached_operator(command: &str) -> Option<&'static str> {
    let bytes = command.as_bytes();
    let (mut single, mut double, mut backtick, mut depth) = (false, false, false, 0u32);
    let mut i = 0;
    while i < bytes.len() {
        let (c, next) = (bytes[i], bytes.get(i + 1).copied());
        let quoted = single || double || backtick || depth > 0;
        match c {
            b'\\' if !single => i += 1,
            b'\'' if !double && !backtick && depth == 0 => single = !single,
            b'"' if !single => double = !double,
            b'`' if !single => backtick = !backtick,
            b'$' if !single && next == Some(b'(') => {
                depth += 1;
                i += 1;
            }
            b')' if depth > 0 && !single => depth -= 1,
            _ if quoted => {}
            b';' => return Some(";"),
            b'\n' => return Some("a newline"),
            b'&' if next == Some(b'&') => return Some("&&"),
            b'|' if next == Some(b'|') => return Some("||"),
            b'|' => return Some("|"),
            _ => {}
        }
        i += 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_operator_after_which_nothing_runs_is_found_outside_quotes() {
        for (command, operator) in [
            ("a; b", ";"),
            ("a && b", "&&"),
            ("a || b", "||"),
            ("a | b", "|"),
            ("a\nb", "a newline"),
            ("x='1;2' a;b", ";"),
        ] {
            assert_eq!(unreached_operator(command), Some(operator), "{command}");
        }
        for command in [
            "helper & exec plant --x",
            "sh -c 'echo $$ > f; exec sleep 60' & exec plant",
            "plant \"a;b\" --y=$(echo 1; echo 2) `date; date` a\\;b",
        ] {
            assert_eq!(unreached_operator(command), None, "{command}");
        }
    }
}
