//! Text to tokens (SPEC §2). Owns the token set, keyword table, comments, number and string
//! literals, and the lexical diagnostics (unterminated comment or string, stray character,
//! number out of range). It never fails: bad input becomes a diagnostic and lexing goes on.
//! Knows nothing about the grammar.
//!
//! Choices made here:
//! - Keywords are case-insensitive and reserved, except `extern`, `external` and `forward`,
//!   which are ordinary names that the parser recognises after a routine heading.
//! - Identifiers are a letter or `_` followed by letters, digits and `_`; "letter" includes
//!   non-ASCII letters (`Lumière`, `π`), because the report writes French. Their lookup key
//!   is the Unicode lower case ([`crate::ast::Ident::new`]).
//! - `1..10` is `1`, `..`, `10`: a `.` only starts a fraction when a digit follows it.
//! - `1e-3` is a real; `2e` is the integer `2` then the name `e` (the parser complains).
//! - `<<` and `>>` are always the vector brackets, so `a >> b` is not a comparison.
//! - A string cannot span lines; `''` inside it is one quote.

use crate::diag::{Diagnostic, clip, escape, needs_escape};
use crate::span::{FileId, Span};

#[derive(Clone, Debug, PartialEq)]
pub enum TokenKind {
    /// A name; its text is the token's span.
    Ident,
    Int(i64),
    Real(f64),
    /// A string literal with `''` already turned into `'`.
    Str(String),

    // Keywords.
    Program,
    Module,
    Uses,
    Const,
    Var,
    Param,
    Function,
    Procedure,
    Transform,
    Begin,
    End,
    If,
    Then,
    Else,
    For,
    To,
    Downto,
    Do,
    While,
    Repeat,
    Until,
    With,
    Draw,
    Array,
    Packed,
    Of,
    Div,
    Mod,
    And,
    Or,
    Not,
    True,
    False,

    // Punctuation.
    /// `:=`
    Assign,
    /// `<=`
    Le,
    /// `>=`
    Ge,
    /// `<>`
    Ne,
    /// `..`
    DotDot,
    Dot,
    Comma,
    Semi,
    Colon,
    LParen,
    RParen,
    LBracket,
    RBracket,
    Plus,
    Minus,
    Star,
    Slash,
    Eq,
    Lt,
    Gt,
    /// `<<`
    LVec,
    /// `>>`
    RVec,

    /// End of input (always the last token; its span is empty, at the end of the text).
    Eof,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Token {
    pub kind: TokenKind,
    pub span: Span,
}

const KEYWORDS: &[(&str, TokenKind)] = &[
    ("program", TokenKind::Program),
    ("module", TokenKind::Module),
    ("uses", TokenKind::Uses),
    ("const", TokenKind::Const),
    ("var", TokenKind::Var),
    ("param", TokenKind::Param),
    ("function", TokenKind::Function),
    ("procedure", TokenKind::Procedure),
    ("transform", TokenKind::Transform),
    ("begin", TokenKind::Begin),
    ("end", TokenKind::End),
    ("if", TokenKind::If),
    ("then", TokenKind::Then),
    ("else", TokenKind::Else),
    ("for", TokenKind::For),
    ("to", TokenKind::To),
    ("downto", TokenKind::Downto),
    ("do", TokenKind::Do),
    ("while", TokenKind::While),
    ("repeat", TokenKind::Repeat),
    ("until", TokenKind::Until),
    ("with", TokenKind::With),
    ("draw", TokenKind::Draw),
    ("array", TokenKind::Array),
    ("packed", TokenKind::Packed),
    ("of", TokenKind::Of),
    ("div", TokenKind::Div),
    ("mod", TokenKind::Mod),
    ("and", TokenKind::And),
    ("or", TokenKind::Or),
    ("not", TokenKind::Not),
    ("true", TokenKind::True),
    ("false", TokenKind::False),
];

/// The keyword spelled `word` (any case), if it is one.
pub fn keyword(word: &str) -> Option<TokenKind> {
    KEYWORDS
        .iter()
        .find(|(k, _)| k.eq_ignore_ascii_case(word))
        .map(|(_, t)| t.clone())
}

impl TokenKind {
    /// How a token is named in a diagnostic ("`begin`", "a number", …).
    pub fn describe(&self) -> String {
        let fixed = match self {
            TokenKind::Ident => return "a name".into(),
            TokenKind::Int(_) | TokenKind::Real(_) => return "a number".into(),
            TokenKind::Str(_) => return "a string".into(),
            TokenKind::Eof => return "end of file".into(),
            TokenKind::Assign => ":=",
            TokenKind::Le => "<=",
            TokenKind::Ge => ">=",
            TokenKind::Ne => "<>",
            TokenKind::DotDot => "..",
            TokenKind::Dot => ".",
            TokenKind::Comma => ",",
            TokenKind::Semi => ";",
            TokenKind::Colon => ":",
            TokenKind::LParen => "(",
            TokenKind::RParen => ")",
            TokenKind::LBracket => "[",
            TokenKind::RBracket => "]",
            TokenKind::Plus => "+",
            TokenKind::Minus => "-",
            TokenKind::Star => "*",
            TokenKind::Slash => "/",
            TokenKind::Eq => "=",
            TokenKind::Lt => "<",
            TokenKind::Gt => ">",
            TokenKind::LVec => "<<",
            TokenKind::RVec => ">>",
            kw => KEYWORDS
                .iter()
                .find(|(_, t)| t == kw)
                .map_or("?", |(k, _)| k),
        };
        format!("`{fixed}`")
    }
}

/// Splits `text` into tokens (comments and blanks dropped), ending with [`TokenKind::Eof`].
pub fn lex(file: FileId, text: &str) -> (Vec<Token>, Vec<Diagnostic>) {
    let mut lx = Lexer {
        file,
        text,
        bytes: text.as_bytes(),
        pos: 0,
        toks: Vec::new(),
        diags: Vec::new(),
        last_stray: None,
        stray_run: 0,
    };
    lx.run();
    let end = text.len();
    lx.toks.push(Token {
        kind: TokenKind::Eof,
        span: Span::new(file, end, end),
    });
    (lx.toks, lx.diags)
}

struct Lexer<'a> {
    file: FileId,
    text: &'a str,
    bytes: &'a [u8],
    pos: usize,
    toks: Vec<Token>,
    diags: Vec<Diagnostic>,
    /// Index in `diags` of the last stray-character diagnostic, to merge runs.
    last_stray: Option<usize>,
    /// Characters in that diagnostic's run.
    stray_run: usize,
}

/// Characters of a token's text a message quotes (a 10 MB number is named by its start).
pub const SHOWN_TOKEN: usize = 40;

/// Lexical diagnostics kept at most (more than the parser reports, so it can say some were cut).
const MAX_DIAGNOSTICS: usize = 200;

fn is_ident_start(c: char) -> bool {
    c == '_' || c.is_alphabetic()
}

fn is_ident_continue(c: char) -> bool {
    c == '_' || c.is_alphanumeric()
}

impl Lexer<'_> {
    fn peek(&self, ahead: usize) -> u8 {
        self.bytes.get(self.pos + ahead).copied().unwrap_or(0)
    }

    fn span(&self, start: usize) -> Span {
        Span::new(self.file, start, self.pos)
    }

    fn push(&mut self, kind: TokenKind, start: usize) {
        let span = self.span(start);
        self.toks.push(Token { kind, span });
    }

    fn run(&mut self) {
        // A BOM is normally stripped by `SourceFile::new`; tolerate one in raw text too.
        if self.text.starts_with('\u{feff}') {
            self.pos = 3;
        }
        while self.pos < self.bytes.len() {
            let start = self.pos;
            let b = self.bytes[self.pos];
            match b {
                b' ' | b'\t' | b'\r' | b'\n' | b'\x0c' => self.pos += 1,
                b'{' => self.block_comment(start, 1, "}"),
                b'(' if self.peek(1) == b'*' => self.block_comment(start, 2, "*)"),
                b'/' if self.peek(1) == b'/' => {
                    while self.pos < self.bytes.len() && self.bytes[self.pos] != b'\n' {
                        self.pos += 1;
                    }
                }
                b'0'..=b'9' => self.number(start),
                b'\'' => self.string(start),
                _ if b < 0x80 && !b.is_ascii_alphabetic() && b != b'_' => self.punct(start, b),
                _ => {
                    let c = self.text[self.pos..].chars().next().unwrap_or('\0');
                    if is_ident_start(c) {
                        self.ident(start);
                    } else {
                        self.pos += c.len_utf8().max(1);
                        self.stray(start, c);
                    }
                }
            }
        }
    }

    fn block_comment(&mut self, start: usize, open_len: usize, close: &str) {
        self.pos += open_len;
        match self.text[self.pos..].find(close) {
            Some(i) => self.pos += i + close.len(),
            None => {
                let open = &self.text[start..start + open_len];
                self.push_diag(
                    Diagnostic::error(
                        format!("unterminated comment: `{open}` has no closing `{close}`"),
                        Span::new(self.file, start, start + open_len),
                    )
                    .with_primary_text("comment starts here")
                    .with_note("everything after it is part of the comment"),
                );
                self.pos = self.bytes.len();
            }
        }
    }

    fn ident(&mut self, start: usize) {
        for (i, c) in self.text[self.pos..].char_indices() {
            if !is_ident_continue(c) {
                self.pos += i;
                let kind = keyword(&self.text[start..self.pos]).unwrap_or(TokenKind::Ident);
                return self.push(kind, start);
            }
        }
        self.pos = self.bytes.len();
        let kind = keyword(&self.text[start..self.pos]).unwrap_or(TokenKind::Ident);
        self.push(kind, start);
    }

    fn digits(&mut self) {
        while self.peek(0).is_ascii_digit() {
            self.pos += 1;
        }
    }

    fn number(&mut self, start: usize) {
        self.digits();
        let mut real = false;
        if self.peek(0) == b'.' && self.peek(1).is_ascii_digit() {
            real = true;
            self.pos += 1;
            self.digits();
        }
        if matches!(self.peek(0), b'e' | b'E') {
            let sign = usize::from(matches!(self.peek(1), b'+' | b'-'));
            if self.peek(1 + sign).is_ascii_digit() {
                real = true;
                self.pos += 1 + sign;
                self.digits();
            }
        }
        let s = &self.text[start..self.pos];
        let kind = if real {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() => TokenKind::Real(v),
                _ => {
                    self.push_diag(Diagnostic::error(
                        format!("number `{}` is out of range", clip(s, SHOWN_TOKEN)),
                        self.span(start),
                    ));
                    TokenKind::Real(0.0)
                }
            }
        } else {
            match s.parse::<i64>() {
                Ok(v) => TokenKind::Int(v),
                Err(_) => {
                    self.push_diag(
                        Diagnostic::error(
                            format!("integer `{}` is too large", clip(s, SHOWN_TOKEN)),
                            self.span(start),
                        )
                        .with_note(
                            "integers are 64-bit; write a real such as `1e20` for larger values",
                        ),
                    );
                    TokenKind::Int(0)
                }
            }
        };
        self.push(kind, start);
    }

    fn string(&mut self, start: usize) {
        self.pos += 1;
        let mut value = String::new();
        while let Some(c) = self.text[self.pos..].chars().next() {
            match c {
                '\'' if self.peek(1) == b'\'' => {
                    value.push('\'');
                    self.pos += 2;
                }
                '\'' => {
                    self.pos += 1;
                    return self.push(TokenKind::Str(value), start);
                }
                '\n' | '\r' => break,
                c => {
                    value.push(c);
                    self.pos += c.len_utf8();
                }
            }
        }
        self.push_diag(
            Diagnostic::error("unterminated string", self.span(start))
                .with_primary_text("this string has no closing quote on its line")
                .with_note("a quote inside a string is written twice: 'l''orange'"),
        );
        self.push(TokenKind::Str(value), start);
    }

    fn punct(&mut self, start: usize, b: u8) {
        use TokenKind as T;
        let next = self.peek(1);
        let (kind, len) = match (b, next) {
            (b':', b'=') => (T::Assign, 2),
            (b'<', b'=') => (T::Le, 2),
            (b'>', b'=') => (T::Ge, 2),
            (b'<', b'>') => (T::Ne, 2),
            (b'<', b'<') => (T::LVec, 2),
            (b'>', b'>') => (T::RVec, 2),
            (b'.', b'.') => (T::DotDot, 2),
            (b'.', _) => (T::Dot, 1),
            (b',', _) => (T::Comma, 1),
            (b';', _) => (T::Semi, 1),
            (b':', _) => (T::Colon, 1),
            (b'(', _) => (T::LParen, 1),
            (b')', _) => (T::RParen, 1),
            (b'[', _) => (T::LBracket, 1),
            (b']', _) => (T::RBracket, 1),
            (b'+', _) => (T::Plus, 1),
            (b'-', _) => (T::Minus, 1),
            (b'*', _) => (T::Star, 1),
            (b'/', _) => (T::Slash, 1),
            (b'=', _) => (T::Eq, 1),
            (b'<', _) => (T::Lt, 1),
            (b'>', _) => (T::Gt, 1),
            _ => {
                self.pos += 1;
                return self.stray(start, b as char);
            }
        };
        self.pos += len;
        self.push(kind, start);
    }

    fn stray(&mut self, start: usize, c: char) {
        // A run of stray characters is one diagnostic (a pasted binary is not a million).
        if let Some(prev) = self.last_stray.and_then(|i| self.diags.get_mut(i))
            && let Some(label) = prev.labels.first_mut()
            && label.span.end as usize == start
        {
            let span = Span::new(self.file, label.span.start as usize, self.pos);
            label.span = span;
            self.stray_run += 1;
            // Past 17 characters the message (16 and `…`) no longer changes: the run is
            // linear, not one message per character.
            if self.stray_run <= 17 {
                let run = &self.text[span.range()];
                let shown = escape(&clip(run, 16)).into_owned();
                prev.message = format!("unexpected characters `{shown}`");
            }
            return;
        }
        let shown = if needs_escape(c) {
            format!("U+{:04X}", c as u32)
        } else {
            format!("`{c}`")
        };
        let mut d = Diagnostic::error(format!("unexpected character {shown}"), self.span(start));
        if c == '"' {
            d = d.with_note("strings are written in single quotes: 'VASE'");
        } else if c == '}' {
            d = d.with_note("a `}` with no `{` before it");
        }
        self.last_stray = Some(self.diags.len());
        self.stray_run = 1;
        self.push_diag(d);
    }

    /// Records a diagnostic; past [`MAX_DIAGNOSTICS`] they are dropped (the parser notes that
    /// some were not reported).
    fn push_diag(&mut self, d: Diagnostic) {
        if self.diags.len() < MAX_DIAGNOSTICS {
            self.diags.push(d);
        } else {
            self.last_stray = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kinds(text: &str) -> Vec<TokenKind> {
        let (toks, diags) = lex(FileId(0), text);
        assert!(diags.is_empty(), "{diags:?}");
        toks.into_iter().map(|t| t.kind).collect()
    }

    fn texts(text: &str) -> Vec<String> {
        let (toks, _) = lex(FileId(0), text);
        toks.iter()
            .map(|t| text[t.span.range()].to_string())
            .collect()
    }

    use TokenKind as T;

    #[test]
    fn keywords_are_case_insensitive() {
        assert_eq!(
            kinds("BEGIN Begin begin"),
            vec![T::Begin, T::Begin, T::Begin, T::Eof]
        );
        assert_eq!(kinds("ExTeRn Foo"), vec![T::Ident, T::Ident, T::Eof]);
        assert_eq!(kinds("TRUE false"), vec![T::True, T::False, T::Eof]);
    }

    #[test]
    fn numbers() {
        assert_eq!(
            kinds("12 0.5 1e-3 1.5E+2 2E3"),
            vec![
                T::Int(12),
                T::Real(0.5),
                T::Real(1e-3),
                T::Real(150.0),
                T::Real(2000.0),
                T::Eof
            ]
        );
        assert_eq!(
            kinds("1..10"),
            vec![T::Int(1), T::DotDot, T::Int(10), T::Eof]
        );
        assert_eq!(kinds("1,49"), vec![T::Int(1), T::Comma, T::Int(49), T::Eof]);
        assert_eq!(texts("2e x"), vec!["2", "e", "x", ""]);
        assert_eq!(kinds("3.x"), vec![T::Int(3), T::Dot, T::Ident, T::Eof]);
    }

    #[test]
    fn big_integer_is_a_diagnostic() {
        let (toks, diags) = lex(FileId(0), "99999999999999999999999");
        assert_eq!(toks[0].kind, T::Int(0));
        assert_eq!(diags.len(), 1);
        assert!(diags[0].message.contains("too large"));
    }

    #[test]
    fn strings_with_doubled_quote() {
        assert_eq!(
            kinds("'VASE' 'l''orange' ''"),
            vec![
                T::Str("VASE".into()),
                T::Str("l'orange".into()),
                T::Str(String::new()),
                T::Eof
            ]
        );
    }

    #[test]
    fn unterminated_string_stops_at_line_end() {
        let (toks, diags) = lex(FileId(0), "'abc\nx");
        assert_eq!(toks[0].kind, T::Str("abc".into()));
        assert_eq!(toks[1].kind, T::Ident);
        assert_eq!(diags.len(), 1);
        assert_eq!(diags[0].message, "unterminated string");
        assert_eq!(diags[0].primary_span().map(|s| s.range()), Some(0..4));
    }

    #[test]
    fn comments() {
        assert_eq!(
            kinds("a { x } b (* y \n z *) c // d\n e"),
            vec![T::Ident; 4]
                .into_iter()
                .chain([T::Eof])
                .collect::<Vec<_>>()
        );
        assert_eq!(kinds("(a)"), vec![T::LParen, T::Ident, T::RParen, T::Eof]);
    }

    #[test]
    fn unterminated_comments() {
        for src in ["a { b", "a (* b *", "{"] {
            let (toks, diags) = lex(FileId(0), src);
            assert_eq!(diags.len(), 1, "{src}");
            assert!(diags[0].message.starts_with("unterminated comment"));
            assert_eq!(toks.last().map(|t| &t.kind), Some(&T::Eof));
        }
    }

    #[test]
    fn punctuation() {
        assert_eq!(
            kinds(":= <= >= <> .. . , ; : ( ) [ ] + - * / = < > << >>"),
            vec![
                T::Assign,
                T::Le,
                T::Ge,
                T::Ne,
                T::DotDot,
                T::Dot,
                T::Comma,
                T::Semi,
                T::Colon,
                T::LParen,
                T::RParen,
                T::LBracket,
                T::RBracket,
                T::Plus,
                T::Minus,
                T::Star,
                T::Slash,
                T::Eq,
                T::Lt,
                T::Gt,
                T::LVec,
                T::RVec,
                T::Eof
            ]
        );
        assert_eq!(
            texts("<< -45, -45>>"),
            vec!["<<", "-", "45", ",", "-", "45", ">>", ""]
        );
        assert_eq!(texts("a.b.c"), vec!["a", ".", "b", ".", "c", ""]);
    }

    #[test]
    fn stray_characters_are_diagnostics() {
        let (toks, diags) = lex(FileId(0), "a @ b \"c\" •");
        assert_eq!(toks.iter().filter(|t| t.kind == T::Ident).count(), 3);
        assert_eq!(diags.len(), 4);
        assert_eq!(diags[0].message, "unexpected character `@`");
        assert_eq!(diags[3].message, "unexpected character `•`");
        assert_eq!(diags[3].primary_span().map(|s| s.range()), Some(10..13));
    }

    #[test]
    fn runs_of_stray_characters_are_one_diagnostic_and_diagnostics_are_capped() {
        let (_, d) = lex(FileId(0), "x @@@ y ##");
        assert_eq!(d.len(), 2);
        assert_eq!(d[0].message, "unexpected characters `@@@`");
        assert_eq!(d[0].primary_span().map(|s| s.range()), Some(2..5));
        let (_, d) = lex(FileId(0), &"@".repeat(100_000));
        assert_eq!(d.len(), 1);
        assert_eq!(
            d[0].message,
            format!("unexpected characters `{}…`", "@".repeat(16))
        );
        let (_, d) = lex(FileId(0), &"@ ".repeat(100_000));
        assert_eq!(d.len(), MAX_DIAGNOSTICS);
    }

    #[test]
    fn huge_tokens_are_one_token_and_messages_quote_a_prefix() {
        let n = 10_000_000;
        let ident = "a".repeat(n);
        let (toks, d) = lex(FileId(0), &ident);
        assert!(d.is_empty());
        assert_eq!((toks.len(), toks[0].span.range()), (2, 0..n));
        let (toks, d) = lex(FileId(0), &format!("'{ident}'"));
        assert!(d.is_empty());
        assert!(matches!(&toks[0].kind, T::Str(s) if s.len() == n));
        for (text, want) in [
            (
                "7".repeat(n),
                format!("integer `{}…` is too large", "7".repeat(SHOWN_TOKEN)),
            ),
            (
                format!("1e{}", "9".repeat(n)),
                format!(
                    "number `1e{}…` is out of range",
                    "9".repeat(SHOWN_TOKEN - 2)
                ),
            ),
            (
                "\u{202e}".repeat(n / 3),
                format!("unexpected characters `{}…`", "\\u{202e}".repeat(16)),
            ),
        ] {
            let (toks, d) = lex(FileId(0), &text);
            assert_eq!(toks.len(), if text.starts_with('\u{202e}') { 1 } else { 2 });
            assert_eq!(d.len(), 1);
            assert_eq!(d[0].message, want);
        }
    }

    #[test]
    fn non_ascii_identifiers_and_crlf() {
        assert_eq!(
            texts("Lumière := π;\r\n"),
            vec!["Lumière", ":=", "π", ";", ""]
        );
    }

    #[test]
    fn leading_bom_is_skipped() {
        assert_eq!(texts("\u{feff}begin"), vec!["begin", ""]);
        let (_, d) = lex(FileId(0), "a \u{feff}");
        assert_eq!(d.len(), 1, "a BOM elsewhere is a stray character");
    }

    #[test]
    fn spans_are_byte_ranges() {
        let (toks, _) = lex(FileId(3), "  ab :=1");
        assert_eq!(toks[0].span, Span::new(FileId(3), 2, 4));
        assert_eq!(toks[1].span.range(), 5..7);
        assert_eq!(toks[2].span.range(), 7..8);
        assert_eq!(toks[3].span.range(), 8..8);
    }
}
