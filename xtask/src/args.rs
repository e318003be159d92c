//! A small command-line parser: `--flag value`, `--flag=value`, switches,
//! positionals, and flags taking every value up to the next `--flag`.

use anyhow::{anyhow, bail, Result};

/// Parsed arguments.
pub struct Args {
    items: Vec<(String, Vec<String>)>,
    /// Positional arguments, in order.
    pub positional: Vec<String>,
}

/// The camera options of every command that casts or compares a view.
pub const CAMERA_FLAGS: &[(&str, Arity)] = &[
    ("size", Arity::One),
    ("eye", Arity::One),
    ("target", Arity::One),
    ("up", Arity::One),
    ("fovy", Arity::One),
    ("near", Arity::One),
    ("far", Arity::One),
    ("ortho", Arity::One),
];

/// The scene options besides a positional SCENE (render, view).
pub const SCENE_FLAGS: &[(&str, Arity)] = &[
    ("stock", Arity::One),
    ("subtract", Arity::Many),
    ("grid", Arity::One),
    ("gcode", Arity::One),
    ("tools", Arity::One),
    ("stock-box", Arity::One),
    ("tolerance", Arity::One),
    ("tbl-units", Arity::One),
    ("merge", Arity::One),
];

/// Flag tables joined into one.
pub fn flags(parts: &[&[(&'static str, Arity)]]) -> Vec<(&'static str, Arity)> {
    parts.concat()
}

/// How a flag takes values.
#[derive(Clone, Copy, PartialEq)]
pub enum Arity {
    /// No value.
    Switch,
    /// Exactly one value, given once (a second one is an error, not a
    /// silent replacement).
    One,
    /// One value each time, given any number of times.
    Repeated,
    /// One or more values (up to the next flag).
    Many,
}

impl Args {
    /// Parses `argv` against the known flags.
    pub fn parse(argv: &[String], flags: &[(&str, Arity)]) -> Result<Self> {
        let mut items: Vec<(String, Vec<String>)> = Vec::new();
        let mut positional = Vec::new();
        let mut i = 0;
        while i < argv.len() {
            let a = &argv[i];
            i += 1;
            if let Some(body) = a.strip_prefix("--") {
                let (name, inline) = match body.split_once('=') {
                    Some((n, v)) => (n, Some(v.to_string())),
                    None => (body, None),
                };
                let Some(&(_, arity)) = flags.iter().find(|(f, _)| *f == name) else {
                    let known: Vec<_> = flags.iter().map(|(f, _)| format!("--{f}")).collect();
                    bail!("unknown option `--{name}` (known: {})", known.join(" "));
                };
                let mut vals = Vec::new();
                match arity {
                    Arity::Switch => {
                        if inline.is_some() {
                            bail!("`--{name}` takes no value");
                        }
                    }
                    Arity::One | Arity::Repeated => match inline {
                        Some(v) => vals.push(v),
                        None => {
                            let v = argv
                                .get(i)
                                .ok_or_else(|| anyhow!("`--{name}` needs a value"))?;
                            vals.push(v.clone());
                            i += 1;
                        }
                    },
                    Arity::Many => {
                        vals.extend(inline);
                        while i < argv.len() && !argv[i].starts_with("--") {
                            vals.push(argv[i].clone());
                            i += 1;
                        }
                        if vals.is_empty() {
                            bail!("`--{name}` needs at least one value");
                        }
                    }
                }
                if arity == Arity::One {
                    if let Some((_, old)) = items.iter().find(|(n, _)| n == name) {
                        bail!(
                            "`--{name}` given twice ({} and {}); it takes one value",
                            old[0],
                            vals[0]
                        );
                    }
                }
                items.push((name.to_string(), vals));
            } else {
                positional.push(a.clone());
            }
        }
        Ok(Self { items, positional })
    }

    /// Whether a switch (or any flag) was given.
    pub fn has(&self, name: &str) -> bool {
        self.items.iter().any(|(n, _)| n == name)
    }

    /// The last value of a one-value flag.
    pub fn get(&self, name: &str) -> Option<&str> {
        self.items
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .and_then(|(_, v)| v.first().map(String::as_str))
    }

    /// All values of a flag, over every occurrence.
    pub fn all(&self, name: &str) -> Vec<String> {
        self.items
            .iter()
            .filter(|(n, _)| n == name)
            .flat_map(|(_, v)| v.iter().cloned())
            .collect()
    }

    /// Parses a flag's value.
    pub fn parse_opt<T: std::str::FromStr>(&self, name: &str) -> Result<Option<T>>
    where
        T::Err: std::fmt::Display,
    {
        self.get(name)
            .map(|v| v.parse::<T>().map_err(|e| anyhow!("--{name} {v}: {e}")))
            .transpose()
    }
}

/// Parses `x,y,z`.
pub fn vec3(name: &str, s: &str) -> Result<[f64; 3]> {
    let p: Vec<&str> = s.split(',').collect();
    if p.len() != 3 {
        bail!("--{name} {s}: expected x,y,z");
    }
    let mut out = [0.0f64; 3];
    for (o, t) in out.iter_mut().zip(p) {
        *o = t
            .trim()
            .parse()
            .map_err(|_| anyhow!("--{name} {s}: `{t}` is not a number"))?;
        if !o.is_finite() {
            bail!("--{name} {s}: not finite");
        }
    }
    Ok(out)
}

/// Parses `WxH`.
pub fn size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| anyhow!("--size {s}: expected WxH"))?;
    let w: u32 = w.parse().map_err(|_| anyhow!("--size {s}: bad width"))?;
    let h: u32 = h.parse().map_err(|_| anyhow!("--size {s}: bad height"))?;
    if w == 0 || h == 0 || w as u64 * h as u64 > grid::MAX_PIXELS {
        bail!(
            "--size {s}: need 1 to {} pixels (8192 x 8192)",
            grid::MAX_PIXELS
        );
    }
    Ok((w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(s: &[&str]) -> Vec<String> {
        s.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn parses_flags_values_and_lists() {
        let flags = [
            ("json", Arity::Switch),
            ("size", Arity::One),
            ("subtract", Arity::Many),
        ];
        let a = Args::parse(
            &v(&[
                "menger:3",
                "--size=64x48",
                "--subtract",
                "a.stl",
                "b.stl",
                "--json",
            ]),
            &flags,
        )
        .unwrap();
        assert_eq!(a.positional, ["menger:3"]);
        assert_eq!(a.get("size"), Some("64x48"));
        assert_eq!(a.all("subtract"), ["a.stl", "b.stl"]);
        assert!(a.has("json"));
        assert!(Args::parse(&v(&["--nope"]), &flags).is_err());
        assert!(Args::parse(&v(&["--size"]), &flags).is_err());
        assert!(Args::parse(&v(&["--json=1"]), &flags).is_err());
    }

    #[test]
    fn parses_vectors_and_sizes() {
        assert_eq!(vec3("eye", "1,2.5,-3").unwrap(), [1.0, 2.5, -3.0]);
        assert!(vec3("eye", "1,2").is_err());
        assert!(vec3("eye", "1,nan,2").is_err());
        assert_eq!(size("640x480").unwrap(), (640, 480));
        assert!(size("0x480").is_err());
        assert!(size("640").is_err());
    }
}
