//! RIB requests from tokens: each request is its name followed by every token up to
//! the next name — numbers, strings and bracketed arrays — which [`Args`] then reads
//! against the request's signature (positional arguments, then a parameter list of
//! name/value pairs).

use super::lexer::{LexError, Lexer, Pos, Tok};
use super::params::{Decl, Param, Values};

/// An argument as written.
#[derive(Clone, Debug, PartialEq)]
pub enum ArgVal {
    Num(f64),
    Str(String),
    Nums(Vec<f64>),
    Strs(Vec<String>),
}

impl ArgVal {
    fn describe(&self) -> &'static str {
        match self {
            ArgVal::Num(_) => "a number",
            ArgVal::Str(_) => "a string",
            ArgVal::Nums(_) => "an array of numbers",
            ArgVal::Strs(_) => "an array of strings",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Arg {
    pub v: ArgVal,
    pub at: Pos,
}

/// One request with its raw arguments.
#[derive(Clone, Debug, PartialEq)]
pub struct Call {
    pub name: String,
    pub at: Pos,
    pub args: Vec<Arg>,
}

/// Streams the requests of a RIB text.
pub struct Parser<'a> {
    lex: Lexer<'a>,
    /// A request name read while finishing the previous request.
    pending: Option<(String, Pos)>,
}

impl<'a> Parser<'a> {
    pub fn new(src: &'a [u8]) -> Parser<'a> {
        Parser {
            lex: Lexer::new(src),
            pending: None,
        }
    }

    /// The next request, `Ok(None)` at the end.
    pub fn next_call(&mut self) -> Result<Option<Call>, LexError> {
        let (name, at) = match self.pending.take() {
            Some(p) => p,
            None => match self.lex.next_token()? {
                None => return Ok(None),
                Some((Tok::Ident(n), at)) => (n, at),
                Some((t, at)) => {
                    return Err(LexError {
                        at,
                        msg: format!("expected a request name, found {}", t.describe()),
                    })
                }
            },
        };
        let mut args = Vec::new();
        while let Some((t, tat)) = self.lex.next_token()? {
            let v = match t {
                Tok::Ident(n) => {
                    self.pending = Some((n, tat));
                    break;
                }
                Tok::Num(x) => ArgVal::Num(x),
                Tok::Str(s) => ArgVal::Str(s),
                Tok::Close => {
                    return Err(LexError {
                        at: tat,
                        msg: format!("']' without a matching '[' (in {name})"),
                    })
                }
                Tok::Open => self.array(&name, tat)?,
            };
            args.push(Arg { v, at: tat });
        }
        Ok(Some(Call { name, at, args }))
    }

    /// The rest of an array opened at `open`: all numbers or all strings.
    fn array(&mut self, req: &str, open: Pos) -> Result<ArgVal, LexError> {
        let mut nums = Vec::new();
        let mut strs = Vec::new();
        loop {
            let truncated = |what: String| LexError {
                at: open,
                msg: format!("array of {req} not closed: {what} before its ']'"),
            };
            match self.lex.next_token()? {
                None => return Err(truncated("the file ends".into())),
                Some((Tok::Close, _)) => break,
                Some((Tok::Num(x), at)) => {
                    if !strs.is_empty() {
                        return Err(LexError {
                            at,
                            msg: "array mixes strings and numbers".into(),
                        });
                    }
                    nums.push(x);
                }
                Some((Tok::Str(s), at)) => {
                    if !nums.is_empty() {
                        return Err(LexError {
                            at,
                            msg: "array mixes numbers and strings".into(),
                        });
                    }
                    strs.push(s);
                }
                Some((Tok::Open, at)) => {
                    return Err(LexError {
                        at,
                        msg: "arrays cannot be nested".into(),
                    })
                }
                Some((Tok::Ident(n), _)) => {
                    return Err(truncated(format!("request {n} comes")));
                }
            }
        }
        Ok(if strs.is_empty() {
            ArgVal::Nums(nums)
        } else {
            ArgVal::Strs(strs)
        })
    }
}

/// Reads a request's arguments against its signature; errors name the request.
pub struct Args<'c> {
    pub call: &'c Call,
    next: usize,
}

/// An argument error: where, and what is wrong.
pub type ArgError = (Pos, String);

impl<'c> Args<'c> {
    pub fn new(call: &'c Call) -> Args<'c> {
        Args { call, next: 0 }
    }

    fn name(&self) -> &str {
        &self.call.name
    }

    /// Where the next argument is (or the request, if there is none).
    pub fn here(&self) -> Pos {
        self.call.args.get(self.next).map_or(self.call.at, |a| a.at)
    }

    fn missing(&self, what: &str) -> ArgError {
        (
            self.here(),
            format!("{} needs {what}: too few arguments", self.name()),
        )
    }

    /// `n` numbers, given one by one or as one array of exactly `n` (RIB allows
    /// both, e.g. `Color 1 0 0` and `Color [1 0 0]`). `what` lists them for errors.
    pub fn nums(&mut self, n: usize, what: &str) -> Result<Vec<f64>, ArgError> {
        if let Some(Arg {
            v: ArgVal::Nums(v),
            at,
        }) = self.call.args.get(self.next)
        {
            if v.len() != n {
                return Err((
                    *at,
                    format!(
                        "{} needs {n} numbers ({what}), got an array of {}",
                        self.name(),
                        v.len()
                    ),
                ));
            }
            self.next += 1;
            return Ok(v.clone());
        }
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            match self.call.args.get(self.next) {
                Some(Arg {
                    v: ArgVal::Num(x), ..
                }) => {
                    out.push(*x);
                    self.next += 1;
                }
                Some(a) => {
                    return Err((
                        a.at,
                        format!(
                            "{} needs {n} numbers ({what}), got {k} and then {}",
                            self.name(),
                            a.v.describe()
                        ),
                    ))
                }
                None => {
                    return Err((
                        self.here(),
                        format!("{} needs {n} numbers ({what}), got {k}", self.name()),
                    ))
                }
            }
        }
        Ok(out)
    }

    pub fn num(&mut self, what: &str) -> Result<f64, ArgError> {
        Ok(self.nums(1, what)?[0])
    }

    /// A non-negative integer (a count or an index).
    pub fn count(&mut self, what: &str, max: f64) -> Result<usize, ArgError> {
        let at = self.here();
        let x = self.num(what)?;
        if x < 0.0 || x.fract() != 0.0 || x > max {
            return Err((
                at,
                format!(
                    "{}: {what} must be a whole number in 0..={max}, got {x}",
                    self.name()
                ),
            ));
        }
        Ok(x as usize)
    }

    /// A string, or a one-string array.
    pub fn string(&mut self, what: &str) -> Result<String, ArgError> {
        match self.call.args.get(self.next) {
            Some(Arg {
                v: ArgVal::Str(s), ..
            }) => {
                self.next += 1;
                Ok(s.clone())
            }
            Some(Arg {
                v: ArgVal::Strs(s), ..
            }) if s.len() == 1 => {
                self.next += 1;
                Ok(s[0].clone())
            }
            Some(a) => Err((
                a.at,
                format!(
                    "{} needs a string ({what}), got {}",
                    self.name(),
                    a.v.describe()
                ),
            )),
            None => Err(self.missing(&format!("a string ({what})"))),
        }
    }

    /// An array of numbers (or a lone number, as a one-element array).
    pub fn num_array(&mut self, what: &str) -> Result<(Vec<f64>, Pos), ArgError> {
        match self.call.args.get(self.next) {
            Some(Arg {
                v: ArgVal::Nums(v),
                at,
            }) => {
                self.next += 1;
                Ok((v.clone(), *at))
            }
            Some(Arg {
                v: ArgVal::Num(x),
                at,
            }) => {
                self.next += 1;
                Ok((vec![*x], *at))
            }
            Some(a) => Err((
                a.at,
                format!(
                    "{} needs an array of numbers ({what}), got {}",
                    self.name(),
                    a.v.describe()
                ),
            )),
            None => Err(self.missing(&format!("an array of numbers ({what})"))),
        }
    }

    /// An array of whole numbers ≥ 0.
    pub fn int_array(&mut self, what: &str) -> Result<(Vec<usize>, Pos), ArgError> {
        let (v, at) = self.num_array(what)?;
        let mut out = Vec::with_capacity(v.len());
        for x in v {
            if x < 0.0 || x.fract() != 0.0 || x > f64::from(u32::MAX) {
                return Err((
                    at,
                    format!(
                        "{}: {what} must be whole numbers >= 0, got {x}",
                        self.name()
                    ),
                ));
            }
            out.push(x as usize);
        }
        Ok((out, at))
    }

    /// Is the next argument a number (or an array of numbers)?
    pub fn next_is_num(&self) -> bool {
        matches!(
            self.call.args.get(self.next),
            Some(Arg {
                v: ArgVal::Num(_) | ArgVal::Nums(_),
                ..
            })
        )
    }

    /// Is there another argument at all?
    pub fn more(&self) -> bool {
        self.next < self.call.args.len()
    }

    /// The remaining arguments as a parameter list of (name, value) pairs. Inline
    /// declarations in the names are parsed; a bad one is an error at the name.
    pub fn params(&mut self) -> Result<Vec<Param>, ArgError> {
        let mut out = Vec::new();
        while let Some(a) = self.call.args.get(self.next) {
            let name = match &a.v {
                ArgVal::Str(s) => s.clone(),
                other => {
                    return Err((
                        a.at,
                        format!(
                            "{}: expected a parameter name (a string), got {}",
                            self.name(),
                            other.describe()
                        ),
                    ))
                }
            };
            let Some(v) = self.call.args.get(self.next + 1) else {
                return Err((
                    a.at,
                    format!("{}: parameter \"{name}\" has no value", self.name()),
                ));
            };
            self.next += 2;
            let values = match &v.v {
                ArgVal::Num(x) => Values::Nums(vec![*x]),
                ArgVal::Nums(x) => Values::Nums(x.clone()),
                ArgVal::Str(s) => Values::Strs(vec![s.clone()]),
                ArgVal::Strs(s) => Values::Strs(s.clone()),
            };
            let (inline, name) = if name.contains(char::is_whitespace) {
                let (d, n) =
                    Decl::parse(&name).map_err(|m| (a.at, format!("{}: {m}", self.name())))?;
                let n = n.ok_or_else(|| {
                    (
                        a.at,
                        format!(
                            "{}: inline declaration \"{name}\" has no parameter name",
                            self.name()
                        ),
                    )
                })?;
                (Some(d), n)
            } else {
                (None, name)
            };
            out.push(Param {
                name,
                inline,
                values,
                at: a.at,
                vat: v.at,
            });
        }
        Ok(out)
    }

    /// Errors if arguments are left (a request without a parameter list).
    pub fn end(&self) -> Result<(), ArgError> {
        match self.call.args.get(self.next) {
            None => Ok(()),
            Some(a) => Err((
                a.at,
                format!(
                    "{}: too many arguments ({} extra)",
                    self.name(),
                    self.call.args.len() - self.next
                ),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calls(s: &str) -> Result<Vec<Call>, LexError> {
        let mut p = Parser::new(s.as_bytes());
        let mut out = Vec::new();
        while let Some(c) = p.next_call()? {
            out.push(c);
        }
        Ok(out)
    }

    #[test]
    fn requests_and_arrays() {
        let c = calls("Format 640 480 1\nSurface \"plastic\" \"Ks\" [0.5]\n\"uniform float Kd\" 1\nWorldBegin").unwrap();
        assert_eq!(c.len(), 3);
        assert_eq!(c[1].name, "Surface");
        assert_eq!(c[1].args.len(), 5);
        let mut a = Args::new(&c[1]);
        assert_eq!(a.string("name").unwrap(), "plastic");
        let ps = a.params().unwrap();
        assert_eq!(ps.len(), 2);
        assert_eq!(ps[1].name, "Kd");
        assert!(ps[1].inline.is_some());
        assert_eq!(ps[1].at, Pos { line: 3, col: 1 });
        let mut a = Args::new(&c[0]);
        assert_eq!(a.nums(3, "x y a").unwrap(), vec![640.0, 480.0, 1.0]);
        a.end().unwrap();
    }

    #[test]
    fn malformed_requests() {
        let e = calls("Color [1 1\nWorldBegin").unwrap_err();
        assert_eq!(e.at, Pos { line: 1, col: 7 });
        assert!(e.msg.contains("not closed"), "{}", e.msg);
        let e = calls("Color [1 1").unwrap_err();
        assert!(e.msg.contains("file ends"), "{}", e.msg);
        let e = calls("1 2 3").unwrap_err();
        assert!(e.msg.contains("expected a request name"), "{}", e.msg);
        let e = calls("Color [1 \"a\"]").unwrap_err();
        assert!(e.msg.contains("mixes"), "{}", e.msg);
        let e = calls("Color 1 ]").unwrap_err();
        assert!(e.msg.contains("without a matching"), "{}", e.msg);
        let c = calls("Sphere 1 -1").unwrap();
        let e = Args::new(&c[0])
            .nums(4, "radius zmin zmax thetamax")
            .unwrap_err();
        assert!(e.1.contains("got 2"), "{}", e.1);
        let c = calls("Surface \"plastic\" \"Ks\"").unwrap();
        let mut a = Args::new(&c[0]);
        a.string("name").unwrap();
        assert!(a.params().unwrap_err().1.contains("no value"));
    }
}
