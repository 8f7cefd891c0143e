//! The ASCII RIB lexer (RenderMan Interface 3.2, Appendix C.1 "RIB Binding").
//!
//! A RIB file is a stream of tokens: request names (bare identifiers such as
//! `WorldBegin`), numbers, quoted strings, and the brackets `[` `]` of arrays, which
//! may span any number of lines. `#` starts a comment that runs to the end of the
//! line (`##` structural comments included). Every token keeps the 1-based line and
//! column where it starts, so errors read `file:line:col: what is wrong`.
//!
//! Binary RIB (Appendix C.2) encodes tokens as bytes ≥ 0x80 outside strings; such a
//! byte is refused with a message saying so (strings and comments may hold UTF-8).

/// Where a token starts: 1-based line and column (in bytes, as editors count ASCII).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Pos {
    pub line: u32,
    pub col: u32,
}

/// One token.
#[derive(Clone, Debug, PartialEq)]
pub enum Tok {
    /// A bare identifier: a request name.
    Ident(String),
    Str(String),
    Num(f64),
    Open,
    Close,
}

impl Tok {
    /// How the token is named in error messages.
    pub fn describe(&self) -> String {
        match self {
            Tok::Ident(s) => format!("request {s}"),
            Tok::Str(s) => format!("string \"{s}\""),
            Tok::Num(x) => format!("number {x}"),
            Tok::Open => "'['".into(),
            Tok::Close => "']'".into(),
        }
    }
}

/// A lexing error at a position.
#[derive(Debug, Clone, PartialEq)]
pub struct LexError {
    pub at: Pos,
    pub msg: String,
}

/// Streams the tokens of a RIB text.
pub struct Lexer<'a> {
    src: &'a [u8],
    i: usize,
    line: u32,
    /// Byte offset where the current line starts.
    line_start: usize,
}

impl<'a> Lexer<'a> {
    pub fn new(src: &'a [u8]) -> Lexer<'a> {
        Lexer {
            src,
            i: 0,
            line: 1,
            line_start: 0,
        }
    }

    fn pos(&self) -> Pos {
        Pos {
            line: self.line,
            col: (self.i - self.line_start) as u32 + 1,
        }
    }

    fn err(&self, at: Pos, msg: impl Into<String>) -> LexError {
        LexError {
            at,
            msg: msg.into(),
        }
    }

    fn newline(&mut self) {
        self.line += 1;
        self.line_start = self.i;
    }

    /// Skips white space and comments.
    fn skip(&mut self) {
        while let Some(&c) = self.src.get(self.i) {
            match c {
                b'\n' => {
                    self.i += 1;
                    self.newline();
                }
                b' ' | b'\t' | b'\r' | 0x0c | 0x0b => self.i += 1,
                b'#' => {
                    while self.src.get(self.i).is_some_and(|&c| c != b'\n') {
                        self.i += 1;
                    }
                }
                _ => break,
            }
        }
    }

    /// The next token, `Ok(None)` at the end of the text.
    pub fn next_token(&mut self) -> Result<Option<(Tok, Pos)>, LexError> {
        self.skip();
        let at = self.pos();
        let Some(&c) = self.src.get(self.i) else {
            return Ok(None);
        };
        let tok = match c {
            b'[' => {
                self.i += 1;
                Tok::Open
            }
            b']' => {
                self.i += 1;
                Tok::Close
            }
            b'"' => self.string(at)?,
            b'0'..=b'9' | b'-' | b'+' | b'.' => self.number(at)?,
            b'a'..=b'z' | b'A'..=b'Z' | b'_' => {
                let start = self.i;
                while self
                    .src
                    .get(self.i)
                    .is_some_and(|c| c.is_ascii_alphanumeric() || *c == b'_')
                {
                    self.i += 1;
                }
                let word = std::str::from_utf8(&self.src[start..self.i]).expect("ASCII");
                // Not RIB numbers, but what a writer printing a NaN or an infinity
                // produces: say so rather than call it an unknown request.
                if matches!(
                    word.to_ascii_lowercase().as_str(),
                    "nan" | "inf" | "infinity"
                ) {
                    return Err(self.err(
                        at,
                        format!("\"{word}\" is not a finite number (RIB numbers must be finite)"),
                    ));
                }
                Tok::Ident(word.to_string())
            }
            c if c >= 0x80 => {
                return Err(self.err(
                    at,
                    format!(
                        "byte 0x{c:02x} outside a string: this looks like binary RIB, which \
                         is not supported (convert it to ASCII RIB, e.g. with catrib)"
                    ),
                ))
            }
            c => {
                let shown = if c.is_ascii_graphic() {
                    format!("'{}'", c as char)
                } else {
                    format!("byte 0x{c:02x}")
                };
                return Err(self.err(at, format!("unexpected {shown}")));
            }
        };
        Ok(Some((tok, at)))
    }

    /// A quoted string with the C escapes of RIB (`\n \t \r \b \f \\ \"`, octal
    /// `\ddd`, and a backslash before a newline to continue the line).
    fn string(&mut self, at: Pos) -> Result<Tok, LexError> {
        self.i += 1;
        let mut out = Vec::new();
        loop {
            let Some(&c) = self.src.get(self.i) else {
                return Err(self.err(at, "unterminated string (no closing '\"')"));
            };
            self.i += 1;
            match c {
                b'"' => break,
                b'\n' => {
                    self.newline();
                    out.push(b'\n');
                }
                b'\\' => {
                    let Some(&e) = self.src.get(self.i) else {
                        return Err(self.err(at, "unterminated string (no closing '\"')"));
                    };
                    self.i += 1;
                    match e {
                        b'n' => out.push(b'\n'),
                        b't' => out.push(b'\t'),
                        b'r' => out.push(b'\r'),
                        b'b' => out.push(8),
                        b'f' => out.push(12),
                        b'\n' => self.newline(),
                        b'0'..=b'7' => {
                            let mut v = u32::from(e - b'0');
                            for _ in 0..2 {
                                match self.src.get(self.i) {
                                    Some(&d @ b'0'..=b'7') => {
                                        v = v * 8 + u32::from(d - b'0');
                                        self.i += 1;
                                    }
                                    _ => break,
                                }
                            }
                            out.push((v & 0xff) as u8);
                        }
                        other => out.push(other),
                    }
                }
                other => out.push(other),
            }
        }
        String::from_utf8(out)
            .map(Tok::Str)
            .map_err(|_| self.err(at, "string is not valid UTF-8"))
    }

    /// An integer or a float (`-1`, `.5`, `2.`, `1e-3`).
    fn number(&mut self, at: Pos) -> Result<Tok, LexError> {
        let start = self.i;
        let b = |i: usize| self.src.get(i).copied().unwrap_or(0);
        if matches!(b(self.i), b'-' | b'+') {
            self.i += 1;
        }
        let mut digits = 0;
        while b(self.i).is_ascii_digit() {
            self.i += 1;
            digits += 1;
        }
        if b(self.i) == b'.' {
            self.i += 1;
            while b(self.i).is_ascii_digit() {
                self.i += 1;
                digits += 1;
            }
        }
        if digits > 0 && matches!(b(self.i), b'e' | b'E') {
            let save = self.i;
            self.i += 1;
            if matches!(b(self.i), b'-' | b'+') {
                self.i += 1;
            }
            if b(self.i).is_ascii_digit() {
                while b(self.i).is_ascii_digit() {
                    self.i += 1;
                }
            } else {
                self.i = save;
            }
        }
        let text = std::str::from_utf8(&self.src[start..self.i]).expect("ASCII");
        // A number runs into the next token only through a delimiter.
        let next = b(self.i);
        if digits == 0 || next.is_ascii_alphanumeric() || next == b'.' || next == b'_' {
            let mut end = self.i;
            while self
                .src
                .get(end)
                .is_some_and(|c| !c.is_ascii_whitespace() && !b"[]\"#".contains(c))
            {
                end += 1;
            }
            let word = String::from_utf8_lossy(&self.src[start..end]);
            let lower = word.to_ascii_lowercase();
            if lower.trim_start_matches(['-', '+']).starts_with("nan")
                || lower.trim_start_matches(['-', '+']).starts_with("inf")
            {
                return Err(self.err(
                    at,
                    format!("\"{word}\" is not a finite number (RIB numbers must be finite)"),
                ));
            }
            return Err(self.err(at, format!("malformed number \"{word}\"")));
        }
        let v: f64 = text
            .parse()
            .map_err(|_| self.err(at, format!("malformed number \"{text}\"")))?;
        if !v.is_finite() || (v as f32).is_infinite() {
            return Err(self.err(
                at,
                format!("number {text} is beyond the range of 32-bit floats"),
            ));
        }
        Ok(Tok::Num(v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toks(s: &str) -> Result<Vec<(Tok, Pos)>, LexError> {
        let mut l = Lexer::new(s.as_bytes());
        let mut out = Vec::new();
        while let Some(t) = l.next_token()? {
            out.push(t);
        }
        Ok(out)
    }

    #[test]
    fn tokens_positions_comments_and_arrays_over_lines() {
        let t =
            toks("Sphere 1 -1 1 360 # a comment [\n  Color [0.5\n .25 2.] \"a\\\"b\"\n").unwrap();
        let kinds: Vec<Tok> = t.iter().map(|x| x.0.clone()).collect();
        assert_eq!(
            kinds,
            vec![
                Tok::Ident("Sphere".into()),
                Tok::Num(1.0),
                Tok::Num(-1.0),
                Tok::Num(1.0),
                Tok::Num(360.0),
                Tok::Ident("Color".into()),
                Tok::Open,
                Tok::Num(0.5),
                Tok::Num(0.25),
                Tok::Num(2.0),
                Tok::Close,
                Tok::Str("a\"b".into()),
            ]
        );
        assert_eq!(t[5].1, Pos { line: 2, col: 3 });
        assert_eq!(t[8].1, Pos { line: 3, col: 2 });
        assert_eq!(t[11].1, Pos { line: 3, col: 10 });
        // Numbers stop at brackets.
        let t = toks("[1 2]").unwrap();
        assert_eq!(t[2].0, Tok::Num(2.0));
        assert_eq!(t[3].0, Tok::Close);
        let t = toks("1e3 -.5e-1 \"\\101\\n\"").unwrap();
        assert_eq!(t[0].0, Tok::Num(1000.0));
        assert_eq!(t[1].0, Tok::Num(-0.05));
        assert_eq!(t[2].0, Tok::Str("A\n".into()));
    }

    #[test]
    fn bad_tokens_have_positions() {
        let e = toks("Color [1\n  \"abc").unwrap_err();
        assert_eq!(e.at, Pos { line: 2, col: 3 });
        assert!(e.msg.contains("unterminated string"), "{}", e.msg);
        let e = toks("Sphere 1 nan 1 360").unwrap_err();
        assert_eq!(e.at, Pos { line: 1, col: 10 });
        assert!(e.msg.contains("finite"), "{}", e.msg);
        let e = toks("Sphere 1 -NaN").unwrap_err();
        assert!(e.msg.contains("finite"), "{}", e.msg);
        let e = toks("Sphere 1e39").unwrap_err();
        assert!(e.msg.contains("32-bit"), "{}", e.msg);
        let e = toks("Sphere 1.2.3").unwrap_err();
        assert!(e.msg.contains("malformed number"), "{}", e.msg);
        let e = toks("WorldBegin\n\u{00e9}").unwrap_err();
        assert!(e.msg.contains("binary RIB"), "{}", e.msg);
        let e = toks("Sphere { 1 }").unwrap_err();
        assert_eq!(e.at, Pos { line: 1, col: 8 });
        // UTF-8 in strings and comments is fine.
        assert!(toks("# café\n\"café\"").is_ok());
    }
}
