//! A small XML writer that escapes every text and attribute value (screen text goes into MTConnect
//! documents as it was read).

/// True for the characters MTConnect's `NameType` (xs:NMTOKEN) allows, in the ASCII subset.
pub fn is_nmtoken_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_' | ':')
}

/// Escapes `s` for text or a double-quoted attribute; characters XML 1.0 cannot carry (most
/// control characters) become U+FFFD.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' | '\n' | '\r' => out.push(c),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => out.push('\u{FFFD}'),
            c => out.push(c),
        }
    }
    out
}

/// Builds a document element by element.
#[derive(Default)]
pub struct Writer {
    out: String,
    open: Vec<&'static str>,
}

impl Writer {
    /// A document with the XML declaration.
    pub fn new() -> Self {
        Writer {
            out: String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"),
            open: Vec::new(),
        }
    }

    fn tag(&mut self, name: &str, attrs: &[(&str, &str)]) {
        self.out.push_str(&"  ".repeat(self.open.len()));
        self.out.push('<');
        self.out.push_str(name);
        for (k, v) in attrs {
            self.out.push(' ');
            self.out.push_str(k);
            self.out.push_str("=\"");
            self.out.push_str(&escape(v));
            self.out.push('"');
        }
    }

    /// Opens `<name attrs...>`; close it with [`Writer::close`].
    pub fn open(&mut self, name: &'static str, attrs: &[(&str, &str)]) {
        self.tag(name, attrs);
        self.out.push_str(">\n");
        self.open.push(name);
    }

    /// `<name attrs.../>`.
    pub fn empty(&mut self, name: &str, attrs: &[(&str, &str)]) {
        self.tag(name, attrs);
        self.out.push_str("/>\n");
    }

    /// `<name attrs...>text</name>`.
    pub fn text(&mut self, name: &str, attrs: &[(&str, &str)], text: &str) {
        self.tag(name, attrs);
        self.out.push('>');
        self.out.push_str(&escape(text));
        self.out.push_str("</");
        self.out.push_str(name);
        self.out.push_str(">\n");
    }

    /// Closes the innermost open element.
    pub fn close(&mut self) {
        if let Some(name) = self.open.pop() {
            self.out.push_str(&"  ".repeat(self.open.len()));
            self.out.push_str("</");
            self.out.push_str(name);
            self.out.push_str(">\n");
        }
    }

    /// The document, with any element still open closed.
    pub fn finish(mut self) -> String {
        while !self.open.is_empty() {
            self.close();
        }
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_and_attributes_are_escaped_and_control_characters_replaced() {
        let mut w = Writer::new();
        w.open("A", &[("x", "1 \"2\" <3> & 'four'")]);
        w.text("B", &[], "G01 <X> & Y\u{1b}[0m");
        w.empty("C", &[("y", "a\u{0}b")]);
        let doc = w.finish();
        assert!(doc.contains(r#"<A x="1 &quot;2&quot; &lt;3&gt; &amp; &apos;four&apos;">"#));
        assert!(doc.contains("<B>G01 &lt;X&gt; &amp; Y\u{FFFD}[0m</B>"));
        assert!(doc.contains(r#"<C y="a\u{FFFD}b"/>"#.replace("\\u{FFFD}", "\u{FFFD}").as_str()));
        assert!(doc.trim_end().ends_with("</A>"));
        assert!(is_nmtoken_char('-') && !is_nmtoken_char(' ') && !is_nmtoken_char('<'));
    }
}
