//! A program line split into words (`G1`, `X-3.5`, `G90.1`) and
//! comments, as RS274/NGC reads it: case and whitespace outside comments
//! do not matter, `( … )` and `;` comments, `%` lines, block delete `/`,
//! line numbers `N`. Parameters (`#`), expressions (`[ ]`) and
//! subroutines (`O`) are refused with the line and the word.

use crate::JobError;

/// One word: a letter and its number.
#[derive(Clone, Debug, PartialEq)]
pub struct Word {
    /// The letter, upper case.
    pub letter: char,
    /// The number.
    pub value: f64,
    /// The word as written, upper case and without spaces (for messages).
    pub text: String,
}

/// One line of a program.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Block {
    /// The words in the order written (`N` words dropped).
    pub words: Vec<Word>,
    /// The comments' texts, trimmed, in order.
    pub comments: Vec<String>,
}

/// Splits line `line` (1-based) of `source_name`.
pub fn parse_line(source_name: &str, line: usize, text: &str) -> Result<Block, JobError> {
    let err = |word: &str, message: &str| JobError::Line {
        source_name: source_name.to_string(),
        line,
        word: word.to_string(),
        message: message.to_string(),
    };
    let mut block = Block::default();
    let t = text.trim_end_matches(['\r', '\n']);
    if t.trim() == "%" {
        return Ok(block);
    }
    let chars: Vec<char> = t.chars().collect();
    let mut i = 0;
    // Block delete: the line runs (the switch is off, as on most machines).
    while i < chars.len() && chars[i].is_whitespace() {
        i += 1;
    }
    if i < chars.len() && chars[i] == '/' {
        i += 1;
    }
    while i < chars.len() {
        let c = chars[i];
        match c {
            _ if c.is_whitespace() => i += 1,
            '(' => {
                let start = i + 1;
                let Some(len) = chars[start..].iter().position(|&c| c == ')') else {
                    return Err(err("(", "comment not closed on its line"));
                };
                let body: String = chars[start..start + len].iter().collect();
                if body.contains('(') {
                    return Err(err("(", "nested comment"));
                }
                block.comments.push(body.trim().to_string());
                i = start + len + 1;
            }
            ';' => {
                let body: String = chars[i + 1..].iter().collect();
                block.comments.push(body.trim().to_string());
                break;
            }
            '#' => {
                return Err(err(
                    "#",
                    "parameters are not supported (write the numbers out)",
                ))
            }
            '[' => return Err(err("[", "expressions are not supported")),
            '%' => return Err(err("%", "`%` is allowed only alone on a line")),
            _ if c.is_ascii_alphabetic() => {
                let letter = c.to_ascii_uppercase();
                i += 1;
                let mut num = String::new();
                while i < chars.len() {
                    let d = chars[i];
                    if d.is_whitespace() {
                        i += 1;
                    } else if d.is_ascii_digit()
                        || d == '.'
                        || ((d == '-' || d == '+') && num.is_empty())
                    {
                        num.push(d);
                        i += 1;
                    } else {
                        break;
                    }
                }
                let text = format!("{letter}{num}");
                if letter == 'O' {
                    // A program number (`O1001`, Fanuc and Haas posts) alone
                    // on its line; O words with more (`o100 sub`, `call`,
                    // `if`) are subroutines and flow control.
                    let rest: String = chars[i..].iter().collect();
                    let code = rest.split(['(', ';']).next().unwrap_or("");
                    if block.words.is_empty() && !code.chars().any(|c| c.is_ascii_alphanumeric()) {
                        continue;
                    }
                    return Err(err(&text, "subroutines and O words are not supported"));
                }
                let digits = num.trim_start_matches(['+', '-']);
                if digits.is_empty() || digits == "." {
                    if i < chars.len() && (chars[i] == '#' || chars[i] == '[') {
                        return Err(err(
                            &format!("{letter}{}", chars[i]),
                            "parameters and expressions are not supported (write the numbers out)",
                        ));
                    }
                    return Err(err(&text, "a letter must be followed by a number"));
                }
                let value: f64 = num.parse().map_err(|_| err(&text, "not a number"))?;
                if letter != 'N' {
                    block.words.push(Word {
                        letter,
                        value,
                        text,
                    });
                }
            }
            _ => return Err(err(&c.to_string(), "unexpected character")),
        }
    }
    Ok(block)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(line: &str) -> Vec<String> {
        parse_line("t.nc", 1, line)
            .unwrap()
            .words
            .into_iter()
            .map(|w| w.text)
            .collect()
    }

    #[test]
    fn words_with_and_without_spaces_in_any_case() {
        assert_eq!(words("G03X3.343 Y3.372"), ["G03", "X3.343", "Y3.372"]);
        assert_eq!(words("S10000M03"), ["S10000", "M03"]);
        assert_eq!(
            words("g1 x-.5 y+2. z 1 . 5"),
            ["G1", "X-.5", "Y+2.", "Z1.5"]
        );
        assert_eq!(words("N0010 G90 G21"), ["G90", "G21"]);
        assert_eq!(words("/G0 X1"), ["G0", "X1"]);
        assert_eq!(words("G90.1"), ["G90.1"]);
        assert!(words("O1001 (PART 7)").is_empty());
    }

    #[test]
    fn comments_of_both_kinds_and_percent_lines() {
        let b = parse_line("t.nc", 1, "G0 X1 (rapid) Y2 ; to the corner").unwrap();
        assert_eq!(b.comments, ["rapid", "to the corner"]);
        assert_eq!(b.words.len(), 3);
        assert_eq!(parse_line("t.nc", 1, "%").unwrap(), Block::default());
        assert_eq!(parse_line("t.nc", 1, "  %\r").unwrap(), Block::default());
        let b = parse_line("t.nc", 1, "(Pocket: Layer 6)").unwrap();
        assert_eq!(b.comments, ["Pocket: Layer 6"]);
        assert!(b.words.is_empty());
    }

    #[test]
    fn refused_constructs_name_line_and_word() {
        for (line, word) in [
            ("G1 X#1", "X#"),
            ("#<depth>=5", "#"),
            ("G1 X[1+2]", "X["),
            ("O100 sub", "O100"),
            ("G0 O100", "O100"),
            ("G1 X", "X"),
            ("G1 X1..2", "X1..2"),
            ("G1 (open", "("),
            ("G1 X1 $", "$"),
            ("G1 % X1", "%"),
        ] {
            let e = parse_line("job.nc", 7, line).unwrap_err();
            let JobError::Line {
                line: l, word: w, ..
            } = &e
            else {
                panic!("{e}")
            };
            assert_eq!((*l, w.as_str()), (7, word), "{line}: {e}");
            assert!(e.to_string().starts_with("job.nc:7: "), "{e}");
        }
    }
}
