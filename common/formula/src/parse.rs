//! The formula language and its parser: text to nodes of the [`Graph`], each remembering the
//! columns it was written at, errors naming the formula, the column and what was expected.
//!
//! Grammar, loosest first: `+ -` (left), `* /` (left), unary `-` and `+`, then `^` (also written
//! `**`, right-associative, tighter than unary minus: `-x1^2` is `-(x1^2)`). A power's exponent
//! must be an integer constant (`x1^2`, `x1^(-1)`, `x1^-1`); a real power is `exp(y*log(x))`.
//! Atoms: numbers (`8`, `2.5`, `.5`, `1e-3`), `x1..xn`, `t`, `pi`, `(expr)` and the calls
//! `sin cos tan tanh exp log sqrt abs sat` of one argument and `min max` of two or more.

use crate::graph::{literal_is_exact, Func, Graph, Id, Origin};
use crate::Component;

/// Why a formula does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{component}, column {column}: {kind}")]
pub struct FormulaError {
    /// The formula.
    pub component: Component,
    /// The column the error is at, 1-based, in characters of the formula's text.
    pub column: usize,
    /// What is wrong there.
    pub kind: FormulaErrorKind,
}

/// What is wrong in a formula.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FormulaErrorKind {
    /// The formula is empty.
    #[error("the formula is empty: expected an expression such as `-x1`")]
    Empty,
    /// A character the language has no use for.
    #[error("unexpected character `{0}`: expected a number, a name, an operator (+ - * / ^) or a parenthesis")]
    UnexpectedChar(char),
    /// A token where another was expected.
    #[error("unexpected `{found}`: expected {expected}")]
    Unexpected {
        /// What was found.
        found: String,
        /// What would have fitted.
        expected: &'static str,
    },
    /// The formula ends where more was expected.
    #[error("the formula ends early: expected {0}")]
    UnexpectedEnd(&'static str),
    /// A name that is neither a variable nor a function.
    #[error("unknown name `{name}`: expected x1..x{n}, t, pi or one of sin cos tan tanh exp log sqrt abs min max sat")]
    UnknownName {
        /// The name.
        name: String,
        /// The system's dimension.
        n: usize,
    },
    /// `x0`, or `x4` in a system of dimension 3.
    #[error("`{name}` is not a variable of this system: it has dimension {n}, variables x1..x{n}")]
    VariableOutOfRange {
        /// The name.
        name: String,
        /// The system's dimension.
        n: usize,
    },
    /// A function called with the wrong number of arguments.
    #[error("`{name}` takes {expected}, not {found}")]
    WrongArity {
        /// The function.
        name: String,
        /// How many it takes.
        expected: &'static str,
        /// How many it was given.
        found: usize,
    },
    /// A number that is not a finite `f64`.
    #[error("`{0}` is not a finite number")]
    BadNumber(String),
    /// A formula nested deeper than [`MAX_DEPTH`](crate::MAX_DEPTH) (parentheses, unary signs, or a chain of terms):
    /// refused so that no formula can exhaust the stack of the recursive passes over it.
    #[error("the formula nests deeper than {MAX_DEPTH} levels (parentheses, signs or terms in a chain): split it into simpler formulas")]
    TooDeep,
    /// A power whose exponent is not an integer constant.
    #[error("the exponent must be an integer constant of magnitude at most 64 (for a real power write exp(y*log(x)))")]
    BadExponent,
}

/// How deep a formula's tree may be (see [`FormulaErrorKind::TooDeep`](crate::FormulaErrorKind::TooDeep)).
pub const MAX_DEPTH: usize = 500;

#[derive(Debug, Clone, PartialEq)]
enum Token {
    Number(f64, bool),
    Name(String),
    Op(char),
    Power,
    Open,
    Close,
    Comma,
}

impl Token {
    fn text(&self) -> String {
        match self {
            Token::Number(v, _) => v.to_string(),
            Token::Name(n) => n.clone(),
            Token::Op(c) => c.to_string(),
            Token::Power => "^".into(),
            Token::Open => "(".into(),
            Token::Close => ")".into(),
            Token::Comma => ",".into(),
        }
    }
}

/// A token and its columns (1-based start, exclusive end).
type Spanned = (Token, usize, usize);

fn lex(text: &str, component: Component) -> Result<Vec<Spanned>, FormulaError> {
    let chars: Vec<char> = text.chars().collect();
    let err = |column, kind| FormulaError {
        component,
        column,
        kind,
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let start = i;
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        let token = if c.is_ascii_digit() || c == '.' {
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            if i < chars.len() && matches!(chars[i], 'e' | 'E') {
                let mut j = i + 1;
                if j < chars.len() && matches!(chars[j], '+' | '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    i = j;
                    while i < chars.len() && chars[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let s: String = chars[start..i].iter().collect();
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Token::Number(v, literal_is_exact(&s)),
                _ => return Err(err(start + 1, FormulaErrorKind::BadNumber(s))),
            }
        } else if c.is_alphabetic() || c == '_' {
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            Token::Name(chars[start..i].iter().collect())
        } else {
            i += 1;
            match c {
                '*' if chars.get(i) == Some(&'*') => {
                    i += 1;
                    Token::Power
                }
                '^' => Token::Power,
                '+' | '-' | '*' | '/' => Token::Op(c),
                '(' => Token::Open,
                ')' => Token::Close,
                ',' => Token::Comma,
                _ => return Err(err(start + 1, FormulaErrorKind::UnexpectedChar(c))),
            }
        };
        out.push((token, start + 1, i + 1));
    }
    Ok(out)
}

/// Parses one formula of a system of dimension `n` into `graph`, returning its root.
pub(crate) fn parse(
    graph: &mut Graph,
    text: &str,
    component: Component,
    n: usize,
) -> Result<Id, FormulaError> {
    let tokens = lex(text, component)?;
    let end_column = text.chars().count() + 1;
    if tokens.is_empty() {
        return Err(FormulaError {
            component,
            column: 1,
            kind: FormulaErrorKind::Empty,
        });
    }
    let mut p = Parser {
        graph,
        tokens,
        pos: 0,
        component,
        n,
        end_column,
        nesting: 0,
    };
    let root = p.expr()?;
    if p.graph.depth(root) > MAX_DEPTH {
        return Err(p.error(1, FormulaErrorKind::TooDeep));
    }
    if let Some((t, col, _)) = p.tokens.get(p.pos) {
        return Err(p.error(
            *col,
            FormulaErrorKind::Unexpected {
                found: t.text(),
                expected: "an operator (+ - * / ^) or the end",
            },
        ));
    }
    Ok(root)
}

struct Parser<'g> {
    graph: &'g mut Graph,
    tokens: Vec<Spanned>,
    pos: usize,
    component: Component,
    n: usize,
    end_column: usize,
    /// How many `unary` calls are open: parentheses and signs nest through it.
    nesting: usize,
}

const OPERAND: &str = "a number, a variable, a function or `(`";

impl Parser<'_> {
    fn error(&self, column: usize, kind: FormulaErrorKind) -> FormulaError {
        FormulaError {
            component: self.component,
            column,
            kind,
        }
    }

    fn peek(&self) -> Option<&Token> {
        self.tokens.get(self.pos).map(|(t, _, _)| t)
    }

    fn start_col(&self) -> usize {
        self.tokens
            .get(self.pos)
            .map_or(self.end_column, |&(_, s, _)| s)
    }

    fn last_end(&self) -> usize {
        self.tokens[self.pos - 1].2
    }

    /// Sets the origin of the nodes about to be built to the columns `start..` the last token.
    fn span(&mut self, start: usize) {
        let end = self.last_end();
        self.graph.origin = Origin {
            component: self.component,
            start,
            end,
            in_derivative: false,
        };
    }

    fn expect(&mut self, want: Token, expected: &'static str) -> Result<(), FormulaError> {
        match self.tokens.get(self.pos) {
            Some((t, _, _)) if *t == want => {
                self.pos += 1;
                Ok(())
            }
            Some((t, col, _)) => Err(self.error(
                *col,
                FormulaErrorKind::Unexpected {
                    found: t.text(),
                    expected,
                },
            )),
            None => Err(self.error(self.end_column, FormulaErrorKind::UnexpectedEnd(expected))),
        }
    }

    fn expr(&mut self) -> Result<Id, FormulaError> {
        let start = self.start_col();
        let mut left = self.term()?;
        while let Some(Token::Op(c @ ('+' | '-'))) = self.peek().cloned() {
            self.pos += 1;
            let right = self.term()?;
            self.span(start);
            left = if c == '+' {
                self.graph.add(left, right)
            } else {
                self.graph.sub(left, right)
            };
        }
        Ok(left)
    }

    fn term(&mut self) -> Result<Id, FormulaError> {
        let start = self.start_col();
        let mut left = self.unary()?;
        while let Some(Token::Op(c @ ('*' | '/'))) = self.peek().cloned() {
            self.pos += 1;
            let right = self.unary()?;
            self.span(start);
            left = if c == '*' {
                self.graph.mul(left, right)
            } else {
                self.graph.div(left, right)
            };
        }
        Ok(left)
    }

    fn unary(&mut self) -> Result<Id, FormulaError> {
        if self.nesting >= MAX_DEPTH {
            return Err(self.error(self.start_col(), FormulaErrorKind::TooDeep));
        }
        self.nesting += 1;
        let result = self.unary_unnested();
        self.nesting -= 1;
        result
    }

    fn unary_unnested(&mut self) -> Result<Id, FormulaError> {
        let start = self.start_col();
        match self.peek() {
            Some(Token::Op('-')) => {
                self.pos += 1;
                let inner = self.unary()?;
                self.span(start);
                Ok(self.graph.neg(inner))
            }
            Some(Token::Op('+')) => {
                self.pos += 1;
                self.unary()
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<Id, FormulaError> {
        let start = self.start_col();
        let base = self.primary()?;
        if self.peek() != Some(&Token::Power) {
            return Ok(base);
        }
        self.pos += 1;
        let exponent_col = self.start_col();
        let exponent = self.unary()?;
        let k = self
            .graph
            .exact_const(exponent)
            .filter(|k| k.fract() == 0.0 && k.abs() <= 64.0);
        let Some(k) = k else {
            return Err(self.error(exponent_col, FormulaErrorKind::BadExponent));
        };
        self.span(start);
        Ok(self.graph.pow(base, k as i32))
    }

    fn primary(&mut self) -> Result<Id, FormulaError> {
        let Some((token, start, _)) = self.tokens.get(self.pos).cloned() else {
            return Err(self.error(self.end_column, FormulaErrorKind::UnexpectedEnd(OPERAND)));
        };
        self.pos += 1;
        match token {
            Token::Number(v, exact) => {
                self.span(start);
                Ok(self.graph.constant(v, exact))
            }
            Token::Open => {
                let inner = self.expr()?;
                self.expect(Token::Close, "`)`")?;
                Ok(inner)
            }
            Token::Name(name) if self.peek() == Some(&Token::Open) => self.call(&name, start),
            Token::Name(name) => self.variable(&name, start),
            other => Err(self.error(
                start,
                FormulaErrorKind::Unexpected {
                    found: other.text(),
                    expected: OPERAND,
                },
            )),
        }
    }

    fn variable(&mut self, name: &str, start: usize) -> Result<Id, FormulaError> {
        self.span(start);
        if name == "t" {
            return Ok(self.graph.time());
        }
        if name == "pi" {
            return Ok(self.graph.constant(std::f64::consts::PI, false));
        }
        if let Some(index) = name
            .strip_prefix('x')
            .filter(|d| !d.is_empty() && d.chars().all(|c| c.is_ascii_digit()))
        {
            return match index.parse::<usize>() {
                Ok(i) if (1..=self.n).contains(&i) => Ok(self.graph.var(i - 1)),
                _ => Err(self.error(
                    start,
                    FormulaErrorKind::VariableOutOfRange {
                        name: name.into(),
                        n: self.n,
                    },
                )),
            };
        }
        Err(self.error(
            start,
            FormulaErrorKind::UnknownName {
                name: name.into(),
                n: self.n,
            },
        ))
    }

    fn call(&mut self, name: &str, start: usize) -> Result<Id, FormulaError> {
        let func = match name {
            "sin" => Some(Func::Sin),
            "cos" => Some(Func::Cos),
            "tan" => Some(Func::Tan),
            "tanh" => Some(Func::Tanh),
            "exp" => Some(Func::Exp),
            "log" => Some(Func::Log),
            "sqrt" => Some(Func::Sqrt),
            "abs" => Some(Func::Abs),
            "sat" => Some(Func::Sat),
            "min" | "max" => None,
            _ => {
                return Err(self.error(
                    start,
                    FormulaErrorKind::UnknownName {
                        name: name.into(),
                        n: self.n,
                    },
                ))
            }
        };
        self.pos += 1; // the `(`
        let mut args = vec![self.expr()?];
        while self.peek() == Some(&Token::Comma) {
            self.pos += 1;
            args.push(self.expr()?);
        }
        self.expect(Token::Close, "`,` or `)`")?;
        self.span(start);
        match func {
            Some(f) if args.len() == 1 => Ok(self.graph.call(f, args[0])),
            Some(_) => Err(self.arity(name, start, "one argument", args.len())),
            None if args.len() < 2 => {
                Err(self.arity(name, start, "two or more arguments", args.len()))
            }
            None => {
                let fold = if name == "min" {
                    Graph::min
                } else {
                    Graph::max
                };
                Ok(args[1..]
                    .iter()
                    .fold(args[0], |acc, &a| fold(self.graph, acc, a)))
            }
        }
    }

    fn arity(
        &self,
        name: &str,
        start: usize,
        expected: &'static str,
        found: usize,
    ) -> FormulaError {
        self.error(
            start,
            FormulaErrorKind::WrongArity {
                name: name.into(),
                expected,
                found,
            },
        )
    }
}
