//! The flattener (see the crate documentation for the output's rules).

use std::collections::{HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// A flattened shader and the files it was made of.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Flattened {
    /// The self-contained source text.
    pub text: String,
    /// Every file read, root first, each once (for `rerun-if-changed`).
    pub files: Vec<PathBuf>,
}

/// Where a problem was found: a file and a 1-based line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct At {
    /// The file.
    pub file: PathBuf,
    /// The line.
    pub line: usize,
}

impl fmt::Display for At {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// The deepest nesting of includes (the root counts as one).
pub const MAX_INCLUDE_DEPTH: usize = 64;
/// The most lines a flattened text may have.
pub const MAX_OUTPUT_LINES: usize = 1 << 18;
/// The largest file read: 16 MiB.
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// Why a file could not be flattened.
#[derive(Debug)]
pub enum EmbedError {
    /// An included file was found nowhere.
    Missing {
        /// The `#include` line.
        at: At,
        /// The name as written.
        name: String,
        /// The paths tried.
        searched: Vec<PathBuf>,
    },
    /// A file includes itself, directly or not.
    Cycle {
        /// Each `#include` of the loop, outermost first.
        chain: Vec<At>,
        /// The file included again.
        file: PathBuf,
    },
    /// A directive that cannot be parsed (`#include` without a proper name,
    /// an unmatched `#endif`, an unterminated conditional).
    Malformed {
        /// The line.
        at: At,
        /// The line's text.
        text: String,
        /// What is wrong.
        message: String,
    },
    /// A file is not UTF-8.
    NotUtf8 {
        /// The file.
        file: PathBuf,
        /// Offset of the first bad byte.
        byte: usize,
        /// The `#include` that named it (none for the root).
        included_from: Option<At>,
    },
    /// Includes nested deeper than [`MAX_INCLUDE_DEPTH`].
    TooDeep {
        /// The `#include` one level too deep.
        at: At,
    },
    /// The output would pass [`MAX_OUTPUT_LINES`] (a file included from
    /// many places, each of which is included from many).
    TooLong {
        /// The `#include` that passed the limit.
        at: At,
    },
    /// A file could not be read.
    Io {
        /// The file.
        file: PathBuf,
        /// The `#include` that named it (none for the root).
        included_from: Option<At>,
        /// Cause.
        source: std::io::Error,
    },
}

impl fmt::Display for EmbedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let from = |o: &Option<At>| {
            o.as_ref()
                .map(|a| format!(" (included from {a})"))
                .unwrap_or_default()
        };
        match self {
            EmbedError::Missing { at, name, searched } => {
                let s: Vec<String> = searched.iter().map(|p| p.display().to_string()).collect();
                write!(
                    f,
                    "{at}: cannot find include `{name}` (searched {})",
                    s.join(", ")
                )
            }
            EmbedError::Cycle { chain, file } => {
                let c: Vec<String> = chain.iter().map(|a| a.to_string()).collect();
                write!(
                    f,
                    "include cycle: {} includes {} again",
                    c.join(" -> "),
                    file.display()
                )
            }
            EmbedError::Malformed { at, text, message } => write!(f, "{at}: {message}: `{text}`"),
            EmbedError::NotUtf8 {
                file,
                byte,
                included_from,
            } => {
                write!(
                    f,
                    "{}: not UTF-8 at byte {byte}{}",
                    file.display(),
                    from(included_from)
                )
            }
            EmbedError::TooDeep { at } => write!(
                f,
                "{at}: includes nested deeper than {MAX_INCLUDE_DEPTH} files"
            ),
            EmbedError::TooLong { at } => write!(
                f,
                "{at}: the flattened text passes {MAX_OUTPUT_LINES} lines (a file included from many places?)"
            ),
            EmbedError::Io {
                file,
                included_from,
                source,
            } => {
                write!(f, "{}: {source}{}", file.display(), from(included_from))
            }
        }
    }
}

/// The message names the cause (an I/O error's text included), so
/// `source` is `None`: a chain of contexts prints it once.
impl std::error::Error for EmbedError {}

/// Flattens shader sources: include directories and the base folder of the
/// names written into `#line` markers.
#[derive(Clone, Debug, Default)]
pub struct Flattener {
    include_dirs: Vec<PathBuf>,
    base: Option<PathBuf>,
}

/// One line classified.
enum Line<'a> {
    Text,
    Include { name: &'a str, system: bool },
    Version,
    Extension,
    PragmaOnce,
    Open,
    Else,
    Close,
    Other,
}

/// The flattening in progress.
struct State<'f> {
    f: &'f Flattener,
    base: PathBuf,
    header: Vec<String>,
    extensions: Vec<String>,
    body: Vec<String>,
    files: Vec<PathBuf>,
    emitted_once: HashSet<PathBuf>,
    texts: HashMap<PathBuf, Rc<str>>,
    stack: Vec<(PathBuf, At)>,
    depth: usize,
    version_seen: bool,
}

impl Flattener {
    /// A flattener without include directories; `#line` names are relative
    /// to the root file's folder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds an include directory (searched in the order added).
    pub fn include_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.include_dirs.push(dir.into());
        self
    }

    /// Writes `#line` file names relative to `dir` (when they lie below it).
    pub fn base(mut self, dir: impl Into<PathBuf>) -> Self {
        self.base = Some(dir.into());
        self
    }

    /// Flattens `root`.
    pub fn flatten(&self, root: &Path) -> Result<Flattened, EmbedError> {
        let base = self
            .base
            .clone()
            .unwrap_or_else(|| root.parent().map(Path::to_path_buf).unwrap_or_default());
        let mut st = State {
            f: self,
            base: canonical(&base),
            header: Vec::new(),
            extensions: Vec::new(),
            body: Vec::new(),
            files: Vec::new(),
            emitted_once: HashSet::new(),
            texts: HashMap::new(),
            stack: Vec::new(),
            depth: 0,
            version_seen: false,
        };
        st.file(root, None)?;
        let mut text = String::new();
        for l in st.header.iter().chain(&st.extensions).chain(&st.body) {
            text.push_str(l);
            text.push('\n');
        }
        Ok(Flattened {
            text,
            files: st.files,
        })
    }
}

/// Reads a file of at most [`MAX_FILE_BYTES`] (a device that never ends
/// included by mistake is refused, not read until memory runs out).
fn read_limited(path: &Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(MAX_FILE_BYTES + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!(
                "larger than the {} MiB a shader file may have",
                MAX_FILE_BYTES >> 20
            ),
        ));
    }
    Ok(bytes)
}

fn canonical(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Parses a directive line (`None` for text). Comments after the directive
/// are allowed.
fn classify(line: &str) -> Result<Line<'_>, String> {
    let t = line.trim_start();
    let Some(rest) = t.strip_prefix('#') else {
        return Ok(Line::Text);
    };
    let rest = rest.trim_start();
    let name_end = rest
        .find(|c: char| !c.is_ascii_alphanumeric() && c != '_')
        .unwrap_or(rest.len());
    let (name, args) = rest.split_at(name_end);
    let args = strip_comment(args).trim();
    Ok(match name {
        "include" => {
            let (open, close, system) = match args.chars().next() {
                Some('"') => ('"', '"', false),
                Some('<') => ('<', '>', true),
                _ => return Err("expected #include \"file\" or #include <file>".into()),
            };
            let inner = &args[open.len_utf8()..];
            let Some(end) = inner.find(close) else {
                return Err("unterminated include name".into());
            };
            if !inner[end + 1..].trim().is_empty() {
                return Err("unexpected text after the include name".into());
            }
            let name = &inner[..end];
            if name.is_empty() {
                return Err("empty include name".into());
            }
            Line::Include { name, system }
        }
        "version" => Line::Version,
        "extension" => Line::Extension,
        "pragma" if args == "once" => Line::PragmaOnce,
        "if" | "ifdef" | "ifndef" => Line::Open,
        "else" | "elif" => Line::Else,
        "endif" => Line::Close,
        _ => Line::Other,
    })
}

fn strip_comment(s: &str) -> &str {
    let a = s.find("//").unwrap_or(s.len());
    let b = s.find("/*").unwrap_or(s.len());
    &s[..a.min(b)]
}

/// Which lines are directives: not those inside block comments.
fn directive_mask(lines: &[&str]) -> Vec<bool> {
    let mut in_comment = false;
    lines
        .iter()
        .map(|l| {
            let starts_in_comment = in_comment;
            let b = l.as_bytes();
            let mut i = 0;
            while i + 1 < b.len() {
                if in_comment {
                    if b[i] == b'*' && b[i + 1] == b'/' {
                        in_comment = false;
                        i += 2;
                        continue;
                    }
                } else if b[i] == b'/' && b[i + 1] == b'/' {
                    break;
                } else if b[i] == b'/' && b[i + 1] == b'*' {
                    in_comment = true;
                    i += 2;
                    continue;
                }
                i += 1;
            }
            !starts_in_comment && l.trim_start().starts_with('#')
        })
        .collect()
}

/// Whether the file's directives form the guard idiom: first `#ifndef G`,
/// then `#define G`, and the `#ifndef`'s `#endif` is the last directive.
fn guard_idiom(lines: &[&str], mask: &[bool]) -> bool {
    let dirs: Vec<&str> = lines
        .iter()
        .zip(mask)
        .filter(|(_, &m)| m)
        .map(|(l, _)| strip_comment(l.trim_start()[1..].trim_start()).trim())
        .collect();
    let (Some(first), Some(second)) = (dirs.first(), dirs.get(1)) else {
        return false;
    };
    let Some(g) = first.strip_prefix("ifndef").map(str::trim) else {
        return false;
    };
    let defines = second
        .strip_prefix("define")
        .map(str::trim)
        .is_some_and(|d| d.split_whitespace().next() == Some(g));
    if !defines || g.is_empty() {
        return false;
    }
    // The #ifndef must close at the very last directive.
    let mut depth = 0i32;
    for (k, d) in dirs.iter().enumerate() {
        if d.starts_with("if") {
            depth += 1;
        } else if d.starts_with("endif") {
            depth -= 1;
            if depth == 0 {
                return k == dirs.len() - 1;
            }
        }
    }
    false
}

fn quote(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

impl State<'_> {
    fn display_name(&self, path: &Path) -> String {
        let c = canonical(path);
        let rel = c
            .strip_prefix(&self.base)
            .map(Path::to_path_buf)
            .unwrap_or(c);
        rel.to_string_lossy().replace('\\', "/")
    }

    fn resolve(
        &self,
        name: &str,
        system: bool,
        from: &Path,
        at: &At,
    ) -> Result<PathBuf, EmbedError> {
        let mut searched = Vec::new();
        let mut candidates = Vec::new();
        if !system {
            candidates.push(from.parent().unwrap_or(Path::new(".")).join(name));
        }
        candidates.extend(self.f.include_dirs.iter().map(|d| d.join(name)));
        for c in candidates {
            if c.is_file() {
                return Ok(c);
            }
            searched.push(c);
        }
        Err(EmbedError::Missing {
            at: at.clone(),
            name: name.to_string(),
            searched,
        })
    }

    fn file(&mut self, path: &Path, from: Option<At>) -> Result<(), EmbedError> {
        let canon = canonical(path);
        // A file included from many places is read once.
        let text = match self.texts.get(&canon) {
            Some(t) => t.clone(),
            None => {
                let bytes = read_limited(path).map_err(|source| EmbedError::Io {
                    file: path.to_path_buf(),
                    included_from: from.clone(),
                    source,
                })?;
                let text: Rc<str> = String::from_utf8(bytes)
                    .map_err(|e| EmbedError::NotUtf8 {
                        file: path.to_path_buf(),
                        byte: e.utf8_error().valid_up_to(),
                        included_from: from.clone(),
                    })?
                    .into();
                self.texts.insert(canon.clone(), text.clone());
                text
            }
        };
        let lines: Vec<&str> = text
            .lines()
            .map(|l| l.strip_suffix('\r').unwrap_or(l))
            .collect();
        let mask = directive_mask(&lines);
        let pragma_once = lines
            .iter()
            .zip(&mask)
            .any(|(l, &m)| m && matches!(classify(l), Ok(Line::PragmaOnce)));
        let once = pragma_once || guard_idiom(&lines, &mask);
        if once
            && (self.emitted_once.contains(&canon) || self.stack.iter().any(|(p, _)| *p == canon))
        {
            // Already emitted unconditionally, or being emitted (its guard
            // makes the nested inclusion empty).
            return Ok(());
        }
        if let Some(pos) = self.stack.iter().position(|(p, _)| *p == canon) {
            let mut chain: Vec<At> = self.stack[pos + 1..]
                .iter()
                .map(|(_, a)| a.clone())
                .collect();
            chain.extend(from);
            return Err(EmbedError::Cycle {
                chain,
                file: path.to_path_buf(),
            });
        }
        if !self.files.contains(&canon) {
            self.files.push(canon.clone());
        }
        let depth_at_entry = self.depth;
        let is_root = from.is_none();
        let name = self.display_name(path);
        // Named after the file's name relative to the base, so the output
        // does not depend on where the tree is checked out.
        let synth_guard = pragma_once.then(|| {
            let mut h: u64 = 0xcbf2_9ce4_8422_2325;
            for b in name.bytes() {
                h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
            }
            format!("CL_EMBED_ONCE_{h:016X}")
        });
        if let Some(g) = &synth_guard {
            self.body.push(format!("#ifndef {g}"));
            self.body.push(format!("#define {g}"));
        }
        if !is_root {
            self.body.push(format!("#line 1 \"{}\"", quote(&name)));
        }
        self.stack.push((
            canon.clone(),
            from.clone().unwrap_or(At {
                file: path.to_path_buf(),
                line: 0,
            }),
        ));
        let mut root_started = !is_root;
        for (k, line) in lines.iter().enumerate() {
            let n = k + 1;
            let at = At {
                file: path.to_path_buf(),
                line: n,
            };
            let kind = if mask[k] {
                classify(line).map_err(|message| EmbedError::Malformed {
                    at: at.clone(),
                    text: line.to_string(),
                    message,
                })?
            } else {
                Line::Text
            };
            if is_root && !root_started {
                // The root's lines start after the header.
                if let Line::Version = kind {
                    self.header.push(line.trim().to_string());
                    self.header
                        .push("#extension GL_GOOGLE_cpp_style_line_directive : enable".into());
                    self.version_seen = true;
                    self.body
                        .push(format!("#line {} \"{}\"", n + 1, quote(&name)));
                    root_started = true;
                    continue;
                }
                if !line.trim().is_empty() && !line.trim_start().starts_with("//") {
                    // No #version first: still mark the file.
                    self.header
                        .push("#extension GL_GOOGLE_cpp_style_line_directive : enable".into());
                    self.body.push(format!("#line {n} \"{}\"", quote(&name)));
                    root_started = true;
                } else {
                    continue;
                }
            }
            match kind {
                Line::Include { name: inc, system } => {
                    if self.stack.len() >= MAX_INCLUDE_DEPTH {
                        return Err(EmbedError::TooDeep { at });
                    }
                    if self.body.len() > MAX_OUTPUT_LINES {
                        return Err(EmbedError::TooLong { at });
                    }
                    let target = self.resolve(inc, system, path, &at)?;
                    self.file(&target, Some(at))?;
                    self.body
                        .push(format!("#line {} \"{}\"", n + 1, quote(&name)));
                }
                Line::Version => self.body.push(String::new()),
                Line::PragmaOnce => self.body.push(String::new()),
                Line::Extension if self.depth == 0 => {
                    self.extensions.push(line.trim().to_string());
                    self.body.push(String::new());
                }
                Line::Open => {
                    self.depth += 1;
                    self.body.push(line.to_string());
                }
                Line::Close => {
                    if self.depth == depth_at_entry {
                        return Err(EmbedError::Malformed {
                            at,
                            text: line.to_string(),
                            message: "#endif without #if".into(),
                        });
                    }
                    self.depth -= 1;
                    self.body.push(line.to_string());
                }
                Line::Else | Line::Extension | Line::Other | Line::Text => {
                    self.body.push(line.to_string())
                }
            }
        }
        if self.depth != depth_at_entry {
            return Err(EmbedError::Malformed {
                at: At {
                    file: path.to_path_buf(),
                    line: lines.len(),
                },
                text: String::new(),
                message: "conditional not closed at the end of the file".into(),
            });
        }
        if synth_guard.is_some() {
            self.body.push("#endif".into());
        }
        self.stack.pop();
        if once && depth_at_entry == 0 {
            self.emitted_once.insert(canon);
        }
        Ok(())
    }
}

/// Rust's keywords, strict and reserved (2024 edition): not a constant's
/// name.
const RUST_KEYWORDS: &[&str] = &[
    "Self", "abstract", "as", "async", "await", "become", "box", "break", "const", "continue",
    "crate", "do", "dyn", "else", "enum", "extern", "false", "final", "fn", "for", "gen", "if",
    "impl", "in", "let", "loop", "macro", "match", "mod", "move", "mut", "override", "priv", "pub",
    "ref", "return", "self", "static", "struct", "super", "trait", "true", "try", "type", "typeof",
    "unsafe", "unsized", "use", "virtual", "where", "while", "yield",
];

/// The flattened text as Rust source: one `pub const NAME: &str`, with a
/// generated-file header naming `root`.
pub fn rust_source(name: &str, root: &Path, text: &str) -> Result<String, String> {
    let valid = name
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !valid || name == "_" {
        return Err(format!("`{name}` is not a Rust identifier"));
    }
    if RUST_KEYWORDS.contains(&name) {
        return Err(format!("`{name}` is a Rust keyword, not a constant's name"));
    }
    // The path goes into comments: one line, whatever its bytes.
    let shown: String = root
        .display()
        .to_string()
        .chars()
        .map(|c| if c.is_control() { '?' } else { c })
        .collect();
    // A raw string needs more `#` than any `"#…` run in the text.
    let mut hashes = 1;
    while text.contains(&format!("\"{}", "#".repeat(hashes))) {
        hashes += 1;
    }
    let h = "#".repeat(hashes);
    Ok(format!(
        "// @generated by `cargo xtask embed {shown}`: do not edit.\n\n/// Flattened shader source of `{shown}`.\npub const {name}: &str = r{h}\"{text}\"{h};\n"
    ))
}
