//! A page's command blocks as the doc test reads them: fenced `console` blocks, their `$ `
//! commands with `\` continuations, `? N` exit codes and expected output, and the
//! `<!-- doc-test: ... -->` directives before them; what breaks the format is a fault at its line.

use super::Failure;

/// One page: its command blocks in order, whether the bridge's tests run it, and the faults of
/// its format (a `sh` block, a directive without a reason, ...).
pub struct Page {
    pub name: String,
    pub bridge: bool,
    pub blocks: Vec<Block>,
    pub faults: Vec<Failure>,
}

/// A `console` block and the directives just before it.
pub struct Block {
    pub line: usize,
    pub skip: Option<String>,
    pub append: Option<String>,
    pub setup: Vec<(usize, String)>,
    pub commands: Vec<Shown>,
}

/// A command as the page shows it, with what it must give.
pub struct Shown {
    /// The line of its `$ `, 1-based.
    pub line: usize,
    /// What `sh -c` runs: the lines after `$ `, a continuation's `\` and newline kept.
    pub text: String,
    /// The exit codes it may give: one, or alternatives (`? 0|1`) where the code is a timing
    /// verdict of the real loop on a loaded machine.
    pub exits: Vec<i32>,
    /// The expected output, trailing spaces and blank lines cut; `None`: not checked.
    pub expected: Option<String>,
}

enum Directive {
    Skip(String),
    Append(String),
    Setup(String),
    PageBridge,
}

const FENCE_LANGUAGES_REFUSED: [&str; 3] = ["sh", "bash", "shell"];

/// Reads page `text`, named `name` in failures.
pub fn parse(name: &str, text: &str) -> Page {
    let mut page = Page {
        name: name.to_string(),
        bridge: false,
        blocks: Vec::new(),
        faults: Vec::new(),
    };
    let lines: Vec<&str> = text.lines().collect();
    let mut pending: Vec<(usize, Directive)> = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let number = i + 1;
        let trimmed = lines[i].trim();
        if let Some(read) = directive(trimmed) {
            match read {
                Ok(Directive::PageBridge) => page.bridge = true,
                Ok(d) => pending.push((number, d)),
                Err(message) => page.fault(number, message),
            }
            i += 1;
            continue;
        }
        if trimmed.is_empty() && !pending.is_empty() {
            i += 1;
            continue;
        }
        let Some((indent, fence, language)) = opening_fence(lines[i]) else {
            page.stray(&mut pending);
            i += 1;
            continue;
        };
        let close = (i + 1..lines.len())
            .find(|&j| closes(lines[j], fence))
            .unwrap_or(lines.len());
        let body: Vec<&str> = lines[i + 1..close]
            .iter()
            .map(|l| strip_indent(l, indent))
            .collect();
        if language == "console" {
            let block = page.console_block(number, &body, std::mem::take(&mut pending));
            page.blocks.push(block);
        } else if FENCE_LANGUAGES_REFUSED.contains(&language.as_str()) {
            page.fault(
                number,
                format!("a `{language}` block: write commands as console blocks"),
            );
        }
        page.stray(&mut pending);
        i = close + 1;
    }
    page.stray(&mut pending);
    page
}

impl Page {
    fn fault(&mut self, line: usize, message: impl Into<String>) {
        self.faults.push(Failure {
            page: self.name.clone(),
            line,
            message: message.into(),
        });
    }

    /// Directives left over: not right before a console block.
    fn stray(&mut self, pending: &mut Vec<(usize, Directive)>) {
        for (line, _) in pending.drain(..) {
            self.fault(
                line,
                "a doc-test directive not right before a console block",
            );
        }
    }

    fn console_block(
        &mut self,
        fence_line: usize,
        body: &[&str],
        directives: Vec<(usize, Directive)>,
    ) -> Block {
        let mut block = Block {
            line: fence_line,
            skip: None,
            append: None,
            setup: Vec::new(),
            commands: Vec::new(),
        };
        for (line, d) in directives {
            match d {
                Directive::Skip(reason) => block.skip = Some(reason),
                Directive::Append(args) => block.append = Some(args),
                Directive::Setup(command) => block.setup.push((line, command)),
                Directive::PageBridge => unreachable!("taken for the page"),
            }
        }
        let mut j = 0;
        while j < body.len() {
            let line = fence_line + 1 + j;
            let Some(first) = command_start(body[j]) else {
                if !body[j].trim().is_empty() {
                    self.fault(line, "output before the block's first `$ ` command");
                }
                j += 1;
                continue;
            };
            let mut text = first.to_string();
            while text.ends_with('\\') && j + 1 < body.len() {
                j += 1;
                text.push('\n');
                text.push_str(body[j]);
            }
            j += 1;
            let mut exits = vec![0];
            if let Some(code) = body.get(j).and_then(|l| l.trim_end().strip_prefix("? ")) {
                match code.split('|').map(|c| c.trim().parse()).collect() {
                    Ok(codes) => exits = codes,
                    Err(_) => self.fault(
                        fence_line + 1 + j,
                        format!(
                            "`? {code}`: the exit code must be a number, or numbers joined by `|`"
                        ),
                    ),
                }
                j += 1;
            }
            let start = j;
            while j < body.len() && command_start(body[j]).is_none() {
                j += 1;
            }
            block.commands.push(Shown {
                line,
                text,
                exits,
                expected: expected_output(&body[start..j]),
            });
        }
        if block.commands.is_empty() {
            self.fault(fence_line, "a console block without a `$ ` command");
        }
        block
    }
}

/// The command after `$ ` (or an empty one for a lone `$`).
fn command_start(line: &str) -> Option<&str> {
    line.strip_prefix("$ ")
        .or_else(|| (line.trim_end() == "$").then_some(""))
}

/// Expected output as compared: trailing spaces cut from each line, trailing blank lines
/// dropped; none left means the output is not checked.
fn expected_output(lines: &[&str]) -> Option<String> {
    let text = super::expect::normalise(&lines.join("\n"));
    (!text.is_empty()).then_some(text)
}

/// `<!-- doc-test: KIND ARGS -->`: `None` for any other line.
fn directive(line: &str) -> Option<Result<Directive, String>> {
    let inner = line.strip_prefix("<!--")?.strip_suffix("-->")?.trim();
    let rest = inner.strip_prefix("doc-test")?;
    let Some(rest) = rest.strip_prefix(':') else {
        return Some(Err(format!(
            "`{line}`: write `<!-- doc-test: KIND ... -->`"
        )));
    };
    let rest = rest.trim();
    let (kind, args) = rest.split_once(char::is_whitespace).unwrap_or((rest, ""));
    let args = args.trim().to_string();
    let needs = |what: &str, d: fn(String) -> Directive| {
        if args.is_empty() {
            Err(format!("`doc-test: {kind}` needs {what}"))
        } else {
            Ok(d(args.clone()))
        }
    };
    Some(match kind {
        "skip" => needs("a reason", Directive::Skip),
        "append" => needs("the arguments to append", Directive::Append),
        "setup" => needs("a command", Directive::Setup),
        "page" if args == "bridge" => Ok(Directive::PageBridge),
        _ => Err(format!(
            "unknown directive `doc-test: {rest}` (skip REASON, append ARGS, setup COMMAND, page \
             bridge)"
        )),
    })
}

/// A fence's indentation, its characters (e.g. "```") and its block's language, lower-case.
fn opening_fence(line: &str) -> Option<(usize, &str, String)> {
    let indent = line.len() - line.trim_start_matches(' ').len();
    let rest = &line[indent..];
    let mark = rest.chars().next().filter(|c| *c == '`' || *c == '~')?;
    let length = rest.len() - rest.trim_start_matches(mark).len();
    // Any indentation (a block in a nested list item): no fenced block may escape the test.
    if length < 3 {
        return None;
    }
    let info = rest[length..].trim();
    let language = info
        .split(|c: char| c.is_whitespace() || c == ',' || c == '{')
        .next()
        .unwrap_or("")
        .to_ascii_lowercase();
    Some((indent, &rest[..length], language))
}

/// Whether `line` closes a block opened by `fence`: the same character, at least as many, alone.
fn closes(line: &str, fence: &str) -> bool {
    let trimmed = line.trim();
    let mark = fence.chars().next().expect("a fence has characters");
    trimmed.len() >= fence.len() && trimmed.chars().all(|c| c == mark)
}

/// A block's line without the indentation of its fence (a block in a list item).
fn strip_indent(line: &str, indent: usize) -> &str {
    let spaces = line.len() - line.trim_start_matches(' ').len();
    &line[spaces.min(indent)..]
}
