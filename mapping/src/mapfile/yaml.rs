//! The part of YAML that map_server descriptors use, read without a YAML library.
//!
//! A descriptor is one block mapping of top-level keys. A value is a scalar (plain,
//! `'single'` or `"double"` quoted, possibly folded over several lines), a flow
//! sequence (`[a, b, c]`, possibly over several lines) or a block sequence of scalars
//! (`- a` lines, indented under the key or level with it). Comments start at a `#`
//! that begins a line or follows whitespace, outside quotes, so `image: my#map.pgm`
//! keeps its `#`. `---`, `%` directives, tags (`!!float`) and anchors are skipped; the
//! first document is read, as yaml-cpp's `LoadFile` does. Anything else valid YAML can
//! say under a key (nested mappings, aliases, block scalars) is kept as
//! [`Node::Unsupported`], so unknown keys may hold it and a known key holding it gets a
//! clear error from the caller.

/// The value of one key.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Node {
    /// No value, `~` or `null`.
    Null,
    /// A scalar's text, unquoted and unescaped.
    Scalar(String),
    Seq(Vec<Node>),
    /// Valid YAML this reader does not interpret; says what it is.
    Unsupported(&'static str),
}

/// One top-level `key: value` pair.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Entry {
    pub key: String,
    pub value: Node,
    /// 1-based line of the key.
    pub line: usize,
}

/// Text that is not YAML this reader understands.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct SyntaxError {
    /// 1-based line.
    pub line: usize,
    pub reason: String,
}

impl std::fmt::Display for SyntaxError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "YAML line {}: {}", self.line, self.reason)
    }
}

/// Reads the top-level mapping of a document, keys in file order (duplicates kept;
/// callers take the first, as yaml-cpp's lookup does).
pub(super) fn parse_document(text: &str) -> Result<Vec<Entry>, SyntaxError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let lines: Vec<&str> = text.lines().collect();
    let mut entries = Vec::new();
    let mut root_indent = None;
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        let trimmed = line.trim_start();
        let err = |reason: &str| SyntaxError {
            line: i + 1,
            reason: reason.to_owned(),
        };
        if is_blank_or_comment(trimmed) {
            i += 1;
            continue;
        }
        if root_indent.is_none() && trimmed.starts_with('%') {
            i += 1; // a directive such as %YAML 1.2
            continue;
        }
        if let Some(rest) = marker(trimmed, "---") {
            if root_indent.is_some() {
                break; // a second document
            }
            if !is_blank_or_comment(rest.trim_start()) {
                return Err(err("content on the `---` line is not supported"));
            }
            i += 1;
            continue;
        }
        if marker(trimmed, "...").is_some() {
            break;
        }
        let indent = indent_of(line);
        let root = *root_indent.get_or_insert(indent);
        if indent != root {
            return Err(err("indentation does not match the keys above"));
        }
        let (key, rest) = split_key(trimmed)
            .map_err(|reason| err(&reason))?
            .ok_or_else(|| err("expected `key: value`"))?;
        let inline_empty = is_blank_or_comment(rest.trim_start());
        // The value's further lines: everything indented deeper than the keys, and
        // `- item` lines level with the keys when the key line has no value.
        let mut end = i + 1;
        let mut last_content = i;
        while end < lines.len() {
            let l = lines[end];
            let lt = l.trim_start();
            if !lt.is_empty() {
                let li = indent_of(l);
                let belongs = li > root || (li == root && inline_empty && is_seq_item(lt));
                if !belongs {
                    if lt.starts_with('#') {
                        end += 1; // a comment level with the keys, between entries
                        continue;
                    }
                    break;
                }
                last_content = end;
            }
            end += 1;
        }
        // A flow list or quoted scalar opened on the key line runs to its closing
        // bracket or quote, however its lines are indented (`origin: [` ... `]`).
        if rest.trim_start().starts_with(['[', '{', '"', '\'']) {
            let mut text = rest.to_owned();
            for l in &lines[i + 1..=last_content] {
                text.push('\n');
                text.push_str(l);
            }
            while still_open(&text) && last_content + 1 < lines.len() {
                last_content += 1;
                text.push('\n');
                text.push_str(lines[last_content]);
            }
        }
        let body = &lines[i + 1..=last_content];
        let value = parse_value(rest, body).map_err(|reason| err(&reason))?;
        entries.push(Entry {
            key,
            value,
            line: i + 1,
        });
        i = last_content + 1;
    }
    Ok(entries)
}

/// Whether the flow collection or quoted scalar that starts `text` is still open at
/// its end.
fn still_open(text: &str) -> bool {
    let mut depth = 0usize;
    let mut quote = None;
    let mut prev = ' ';
    let mut chars = text.trim_start().chars();
    while let Some(c) = chars.next() {
        match quote {
            Some('"') => match c {
                '\\' => {
                    chars.next();
                }
                '"' => quote = None,
                _ => {}
            },
            Some(_) => {
                if c == '\'' {
                    quote = None; // `''` closes and reopens, which ends the same
                }
            }
            None => match c {
                '"' | '\'' if matches!(prev, ' ' | '\t' | '\n' | '[' | '{' | ',') => {
                    quote = Some(c);
                }
                '[' | '{' => depth += 1,
                ']' | '}' => depth = depth.saturating_sub(1),
                '#' if matches!(prev, ' ' | '\t' | '\n') => {
                    for c in chars.by_ref() {
                        if c == '\n' {
                            break;
                        }
                    }
                    prev = '\n';
                    continue;
                }
                _ => {}
            },
        }
        if quote.is_none() && depth == 0 {
            return false;
        }
        prev = c;
    }
    true
}

fn is_blank_or_comment(trimmed: &str) -> bool {
    trimmed.is_empty() || trimmed.starts_with('#')
}

/// `---` or `...` alone or followed by whitespace; returns the rest of the line.
fn marker<'a>(trimmed: &'a str, m: &str) -> Option<&'a str> {
    let rest = trimmed.strip_prefix(m)?;
    (rest.is_empty() || rest.starts_with([' ', '\t'])).then_some(rest)
}

fn indent_of(line: &str) -> usize {
    line.len() - line.trim_start_matches([' ', '\t']).len()
}

fn is_seq_item(trimmed: &str) -> bool {
    trimmed == "-" || trimmed.starts_with("- ") || trimmed.starts_with("-\t")
}

/// Splits `key: rest`. `Ok(None)` when the line holds no mapping key.
fn split_key(trimmed: &str) -> Result<Option<(String, &str)>, String> {
    if trimmed.starts_with(['"', '\'']) {
        let mut cursor = Cursor::new(trimmed);
        let Node::Scalar(key) = cursor.quoted()? else {
            return Ok(None);
        };
        cursor.skip_blanks();
        if cursor.peek() != Some(':') {
            return Ok(None);
        }
        cursor.bump();
        return Ok(cursor.at_separator().then(|| (key, cursor.rest())));
    }
    if trimmed.starts_with(['-', '?', '[', '{', '&', '*', '!', '|', '>']) {
        return Ok(None);
    }
    let bytes = trimmed.as_bytes();
    for (i, &b) in bytes.iter().enumerate() {
        match b {
            b':' if matches!(bytes.get(i + 1), None | Some(b' ' | b'\t')) => {
                let key = trimmed[..i].trim_end();
                if key.is_empty() {
                    return Ok(None);
                }
                return Ok(Some((key.to_owned(), &trimmed[i + 1..])));
            }
            b'#' if i > 0 && matches!(bytes[i - 1], b' ' | b'\t') => return Ok(None),
            _ => {}
        }
    }
    Ok(None)
}

/// The value of a key from the rest of its line and its further lines.
fn parse_value(rest: &str, body: &[&str]) -> Result<Node, String> {
    if is_blank_or_comment(rest.trim_start()) {
        let first = body
            .iter()
            .map(|l| l.trim_start())
            .find(|l| !is_blank_or_comment(l));
        return match first {
            None => Ok(Node::Null),
            Some(l) if is_seq_item(l) => parse_block_seq(body),
            Some(_) => parse_scalar_text(&body.join("\n")),
        };
    }
    let mut text = rest.to_owned();
    for l in body {
        text.push('\n');
        text.push_str(l);
    }
    parse_scalar_text(&text)
}

/// `- item` lines at one indentation; deeper lines continue the item above them.
fn parse_block_seq(body: &[&str]) -> Result<Node, String> {
    let mut items: Vec<String> = Vec::new();
    let mut dash_indent = None;
    for l in body {
        let lt = l.trim_start();
        let li = indent_of(l);
        if lt.is_empty() || (lt.starts_with('#') && dash_indent.is_none()) {
            if let Some(item) = items.last_mut() {
                item.push('\n');
            }
            continue;
        }
        let d = *dash_indent.get_or_insert(li);
        if li == d && is_seq_item(lt) {
            items.push(lt[1..].to_owned());
        } else if li > d {
            let Some(item) = items.last_mut() else {
                return Err("bad indentation in a list".to_owned());
            };
            item.push('\n');
            item.push_str(l);
        } else if lt.starts_with('#') {
            continue;
        } else {
            return Err("bad indentation in a list".to_owned());
        }
    }
    items
        .iter()
        .map(|item| {
            if is_seq_item(item.trim_start()) {
                Ok(Node::Unsupported("a nested list"))
            } else {
                parse_scalar_text(item)
            }
        })
        .collect::<Result<_, _>>()
        .map(Node::Seq)
}

/// One scalar or flow node filling `text` (comments and blank lines aside).
fn parse_scalar_text(text: &str) -> Result<Node, String> {
    let mut cursor = Cursor::new(text);
    let node = cursor.node(false)?;
    cursor.skip_space_and_comments();
    if let Some(c) = cursor.peek() {
        if !matches!(node, Node::Unsupported(_)) {
            return Err(format!("unexpected {c:?} after the value"));
        }
    }
    Ok(node)
}

/// A read position in a value's text.
struct Cursor<'a> {
    text: &'a str,
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn new(text: &'a str) -> Self {
        Self { text, pos: 0 }
    }

    fn peek(&self) -> Option<char> {
        self.text[self.pos..].chars().next()
    }

    fn peek_second(&self) -> Option<char> {
        self.text[self.pos..].chars().nth(1)
    }

    fn prev(&self) -> Option<char> {
        self.text[..self.pos].chars().next_back()
    }

    fn bump(&mut self) -> Option<char> {
        let c = self.peek()?;
        self.pos += c.len_utf8();
        Some(c)
    }

    fn rest(&self) -> &'a str {
        &self.text[self.pos..]
    }

    fn at_separator(&self) -> bool {
        matches!(self.peek(), None | Some(' ' | '\t'))
    }

    fn skip_blanks(&mut self) {
        while matches!(self.peek(), Some(' ' | '\t')) {
            self.bump();
        }
    }

    /// Whitespace, line breaks and comments (a `#` here always follows whitespace,
    /// a line start or an indicator).
    fn skip_space_and_comments(&mut self) {
        loop {
            match self.peek() {
                Some(' ' | '\t' | '\n' | '\r') => {
                    self.bump();
                }
                Some('#') => {
                    while !matches!(self.peek(), None | Some('\n')) {
                        self.bump();
                    }
                }
                _ => return,
            }
        }
    }

    /// A node; `in_flow` inside `[...]`.
    fn node(&mut self, in_flow: bool) -> Result<Node, String> {
        self.skip_space_and_comments();
        // Tags and anchors name a node without changing its text.
        while matches!(self.peek(), Some('!' | '&')) {
            while !matches!(self.peek(), None | Some(' ' | '\t' | '\n' | '\r')) {
                self.bump();
            }
            self.skip_space_and_comments();
        }
        match self.peek() {
            None => Ok(Node::Null),
            Some('"' | '\'') => self.quoted(),
            Some('[') => self.flow_seq(),
            Some('{') => Ok(self.skip_flow("a flow mapping")),
            Some('*') if !in_flow => Ok(Node::Unsupported("an alias")),
            Some('|' | '>') if !in_flow => Ok(Node::Unsupported("a block scalar")),
            Some(',' | ']') if in_flow => Ok(Node::Null),
            Some(_) => self.plain(in_flow),
        }
    }

    /// Skips a balanced flow collection (quotes respected).
    fn skip_flow(&mut self, what: &'static str) -> Node {
        let mut depth = 0usize;
        while let Some(c) = self.peek() {
            match c {
                '[' | '{' => depth += 1,
                ']' | '}' => {
                    depth = depth.saturating_sub(1);
                    if depth == 0 {
                        self.bump();
                        break;
                    }
                }
                '"' | '\'' => {
                    if self.quoted().is_err() {
                        break;
                    }
                    continue;
                }
                _ => {}
            }
            self.bump();
        }
        Node::Unsupported(what)
    }

    fn flow_seq(&mut self) -> Result<Node, String> {
        self.bump(); // '['
        let mut items = Vec::new();
        loop {
            self.skip_space_and_comments();
            match self.peek() {
                None => return Err("unterminated `[`".to_owned()),
                Some(']') => {
                    self.bump();
                    return Ok(Node::Seq(items));
                }
                _ => {}
            }
            items.push(self.node(true)?);
            self.skip_space_and_comments();
            match self.bump() {
                Some(',') => {}
                Some(']') => return Ok(Node::Seq(items)),
                None => return Err("unterminated `[`".to_owned()),
                Some(c) => return Err(format!("expected `,` or `]` in a list, found {c:?}")),
            }
        }
    }

    /// A plain scalar; ends at a comment, at `, ] }` in a flow, and folds line
    /// breaks into spaces (an empty line into a line break).
    fn plain(&mut self, in_flow: bool) -> Result<Node, String> {
        let mut text = String::new();
        let mut pending_breaks = 0usize;
        while let Some(c) = self.peek() {
            let prev_blank = matches!(self.prev(), None | Some(' ' | '\t' | '\n' | '\r'));
            let next_blank = matches!(self.peek_second(), None | Some(' ' | '\t' | '\n' | '\r'));
            match c {
                '#' if prev_blank => break,
                ':' if next_blank => {
                    // `key: value` inside a value is a nested mapping.
                    if in_flow {
                        return Ok(self.skip_flow_item("a mapping inside a list"));
                    }
                    self.pos = self.text.len();
                    return Ok(Node::Unsupported("a nested mapping"));
                }
                ',' | ']' | '}' | '[' | '{' if in_flow => break,
                '\n' => {
                    pending_breaks += 1;
                    self.bump();
                    self.skip_blanks();
                    if self.peek() == Some('\r') {
                        self.bump();
                    }
                    continue;
                }
                '\r' => {
                    self.bump();
                    continue;
                }
                _ => {}
            }
            if pending_breaks > 0 && !matches!(c, ' ' | '\t') {
                let kept = text.trim_end_matches([' ', '\t']).len();
                text.truncate(kept);
                if !text.is_empty() {
                    if pending_breaks == 1 {
                        text.push(' ');
                    } else {
                        text.extend(std::iter::repeat_n('\n', pending_breaks - 1));
                    }
                }
                pending_breaks = 0;
            }
            text.push(c);
            self.bump();
        }
        let text = text.trim_end_matches([' ', '\t']).to_owned();
        Ok(match text.as_str() {
            "" | "~" | "null" | "Null" | "NULL" => Node::Null,
            _ => Node::Scalar(text),
        })
    }

    /// Skips to the end of the current flow item.
    fn skip_flow_item(&mut self, what: &'static str) -> Node {
        while !matches!(self.peek(), None | Some(',' | ']')) {
            if matches!(self.peek(), Some('[' | '{')) {
                self.skip_flow(what);
            } else {
                self.bump();
            }
        }
        Node::Unsupported(what)
    }

    /// A `'single'` or `"double"` quoted scalar, folded over line breaks.
    fn quoted(&mut self) -> Result<Node, String> {
        let Some(quote) = self.bump() else {
            return Ok(Node::Null);
        };
        let mut text = String::new();
        loop {
            let Some(c) = self.bump() else {
                return Err(format!("unterminated {quote}quoted{quote} string"));
            };
            match c {
                '\'' if quote == '\'' => {
                    if self.peek() == Some('\'') {
                        self.bump();
                        text.push('\'');
                    } else {
                        return Ok(Node::Scalar(text));
                    }
                }
                '"' if quote == '"' => return Ok(Node::Scalar(text)),
                '\\' if quote == '"' => {
                    if matches!(self.peek(), Some('\n' | '\r')) {
                        // An escaped line break joins the lines without a space.
                        while matches!(self.peek(), Some('\n' | '\r')) {
                            self.bump();
                        }
                        self.skip_blanks();
                    } else {
                        text.push(self.escape()?);
                    }
                }
                '\n' | '\r' => {
                    if c == '\r' && self.peek() == Some('\n') {
                        self.bump();
                    }
                    let kept = text.trim_end_matches([' ', '\t']).len();
                    text.truncate(kept);
                    let mut breaks = 1;
                    loop {
                        self.skip_blanks();
                        match self.peek() {
                            Some('\n') => {
                                breaks += 1;
                                self.bump();
                            }
                            Some('\r') => {
                                self.bump();
                            }
                            _ => break,
                        }
                    }
                    if breaks == 1 {
                        text.push(' ');
                    } else {
                        text.extend(std::iter::repeat_n('\n', breaks - 1));
                    }
                }
                _ => text.push(c),
            }
        }
    }

    /// The character of a double-quoted escape (after the backslash).
    fn escape(&mut self) -> Result<char, String> {
        let c = self
            .bump()
            .ok_or_else(|| "unterminated \"quoted\" string".to_owned())?;
        let hex = |cursor: &mut Self, digits: usize| -> Result<char, String> {
            let mut value = 0u32;
            for _ in 0..digits {
                let d = cursor
                    .bump()
                    .and_then(|d| d.to_digit(16))
                    .ok_or_else(|| format!("bad \\{c} escape"))?;
                value = value * 16 + d;
            }
            char::from_u32(value).ok_or_else(|| format!("bad \\{c} escape"))
        };
        Ok(match c {
            '0' => '\0',
            'a' => '\u{7}',
            'b' => '\u{8}',
            't' | '\t' => '\t',
            'n' => '\n',
            'v' => '\u{b}',
            'f' => '\u{c}',
            'r' => '\r',
            'e' => '\u{1b}',
            ' ' => ' ',
            '"' => '"',
            '/' => '/',
            '\\' => '\\',
            'N' => '\u{85}',
            '_' => '\u{a0}',
            'L' => '\u{2028}',
            'P' => '\u{2029}',
            'x' => hex(self, 2)?,
            'u' => hex(self, 4)?,
            'U' => hex(self, 8)?,
            other => return Err(format!("unknown escape \\{other}")),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar(s: &str) -> Node {
        Node::Scalar(s.to_owned())
    }

    fn value_of(text: &str, key: &str) -> Node {
        parse_document(text)
            .expect("valid")
            .into_iter()
            .find(|e| e.key == key)
            .map(|e| e.value)
            .expect("key present")
    }

    #[test]
    fn comments_only_outside_quotes_and_after_whitespace() {
        assert_eq!(
            value_of("image: \"my#map.pgm\" # c\n", "image"),
            scalar("my#map.pgm")
        );
        assert_eq!(
            value_of("image: 'my#map.pgm'\n", "image"),
            scalar("my#map.pgm")
        );
        assert_eq!(
            value_of("image: my#map.pgm\n", "image"),
            scalar("my#map.pgm")
        );
        assert_eq!(value_of("image: map.pgm # c\n", "image"), scalar("map.pgm"));
        assert_eq!(value_of("image: map.pgm\t#c\n", "image"), scalar("map.pgm"));
        assert_eq!(
            value_of("image: Bob's map.pgm\n", "image"),
            scalar("Bob's map.pgm")
        );
        assert_eq!(
            value_of("image: 'it''s.pgm'\n", "image"),
            scalar("it's.pgm")
        );
        assert_eq!(
            value_of(r#"image: "a\"b\\c\u0041.pgm""#, "image"),
            scalar("a\"b\\cA.pgm")
        );
        assert_eq!(
            value_of("image: C:/m/x.pgm\n", "image"),
            scalar("C:/m/x.pgm")
        );
    }

    #[test]
    fn sequences_flow_block_and_multi_line() {
        let want = Node::Seq(vec![scalar("-10.0"), scalar("2.5"), scalar("0.0")]);
        assert_eq!(value_of("origin: [-10.0, 2.5, 0.0]", "origin"), want);
        assert_eq!(value_of("origin: [-10.0,2.5,0.0] # c", "origin"), want);
        assert_eq!(
            value_of("origin: [-10.0, # x\n   2.5,\n   0.0]\nnext: 1", "origin"),
            want
        );
        assert_eq!(
            value_of(
                "origin:\n  - -10.0\n  - 2.5 # y\n\n  - 0.0\nnext: 1",
                "origin"
            ),
            want
        );
        // A block list level with its key is valid YAML too.
        assert_eq!(value_of("origin:\n- -10.0\n- 2.5\n- 0.0\n", "origin"), want);
        // A flow list may close level with the keys.
        assert_eq!(
            value_of("origin: [\n  -10.0, 2.5, 0.0\n]\nnext: 1", "origin"),
            want
        );
        assert_eq!(
            value_of("origin: [\n-10.0, # ]\n'2.5', \"0.0\"]\nnext: 1", "origin"),
            want
        );
        assert_eq!(
            value_of("origin: ['-10.0', \"2.5\", 0.0]", "origin"),
            want,
            "quoted items"
        );
    }

    #[test]
    fn documents_nulls_and_structure() {
        let doc = parse_document(
            "\u{feff}%YAML 1.2\n---\n# c\nimage: a.pgm\nextra:\n  nested: 1\n  more: [1, {a: 2}]\nmode:\nnegate: ~\ntag: !!float 0.5\n...\nimage: b.pgm\n",
        )
        .expect("valid");
        let keys: Vec<&str> = doc.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(keys, ["image", "extra", "mode", "negate", "tag"]);
        assert_eq!(doc[0].line, 4);
        assert_eq!(doc[1].value, Node::Unsupported("a nested mapping"));
        assert_eq!(doc[2].value, Node::Null);
        assert_eq!(doc[3].value, Node::Null);
        assert_eq!(doc[4].value, scalar("0.5"));
        // Indented root and CRLF.
        let doc = parse_document("  image: a.pgm\r\n  resolution: 0.05\r\n").expect("valid");
        assert_eq!(doc[1].value, scalar("0.05"));
        // Folded plain and quoted scalars.
        assert_eq!(
            value_of("image:\n  my\n  map.pgm\n", "image"),
            scalar("my map.pgm")
        );
        assert_eq!(
            value_of("image: \"my\n  map.pgm\"\n", "image"),
            scalar("my map.pgm")
        );
    }

    #[test]
    fn syntax_errors_name_the_line() {
        for (text, line) in [
            ("image: a.pgm\nresolution 0.05\n", 2),
            ("image: \"a.pgm\n", 1),
            ("a: 1\norigin: [1, 2\n", 2),
            ("  a: 1\n b: 2\n", 2),
            ("image: \"a\" b\n", 1),
        ] {
            let e = parse_document(text).expect_err(text);
            assert_eq!(e.line, line, "{text:?}: {e}");
        }
    }
}
