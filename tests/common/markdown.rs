//! The repository's Markdown as the document tests read it: every table with the headings it
//! stands under, each cell's text and its code spans, as pulldown-cmark parses them (so that an
//! escaped `\|` or a code span inside a cell is what a renderer shows, not a column break).
#![allow(dead_code)]

use pulldown_cmark::{Event, HeadingLevel, Options, Parser, Tag, TagEnd};

/// One table cell.
#[derive(Clone, Debug, Default)]
pub struct Cell {
    /// The cell's text, code spans in backticks as written.
    pub text: String,
    /// The code spans, without their backticks, in order.
    pub code: Vec<String>,
}

/// One table, with the headings above it.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// The text of the nearest `##` heading above, e.g. "2. Config (TOML)".
    pub section: String,
    /// The text of the nearest `###` heading under that section, code in backticks (e.g.
    /// "`[source]`"); empty when the section has none above the table.
    pub subsection: String,
    /// The header row.
    pub header: Vec<Cell>,
    /// The body rows.
    pub rows: Vec<Vec<Cell>>,
}

impl Table {
    /// The index of the column whose header is `name`.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|c| c.text == name)
    }
}

/// Every table of `markdown`, in order.
pub fn tables(markdown: &str) -> Vec<Table> {
    let mut out = Vec::new();
    let (mut section, mut subsection) = (String::new(), String::new());
    // The heading being read (its level and text), the table being read, the cell being read.
    let mut heading: Option<(HeadingLevel, String)> = None;
    let mut table: Option<Table> = None;
    let mut row: Vec<Cell> = Vec::new();
    let mut cell: Option<Cell> = None;
    for event in Parser::new_ext(markdown, Options::ENABLE_TABLES) {
        match event {
            Event::Start(Tag::Heading { level, .. }) => heading = Some((level, String::new())),
            Event::End(TagEnd::Heading(_)) => {
                if let Some((level, text)) = heading.take() {
                    match level {
                        HeadingLevel::H2 => {
                            section = text;
                            subsection.clear();
                        }
                        HeadingLevel::H3 => subsection = text,
                        _ => {}
                    }
                }
            }
            Event::Start(Tag::Table(_)) => {
                table = Some(Table {
                    section: section.clone(),
                    subsection: subsection.clone(),
                    ..Table::default()
                })
            }
            Event::End(TagEnd::Table) => out.extend(table.take()),
            Event::Start(Tag::TableCell) => cell = Some(Cell::default()),
            Event::End(TagEnd::TableCell) => row.extend(cell.take()),
            Event::End(TagEnd::TableHead) => {
                if let Some(t) = table.as_mut() {
                    t.header = std::mem::take(&mut row);
                }
            }
            Event::End(TagEnd::TableRow) => {
                if let Some(t) = table.as_mut() {
                    t.rows.push(std::mem::take(&mut row));
                }
            }
            Event::Text(s) => {
                if let Some(c) = cell.as_mut() {
                    c.text += &s;
                } else if let Some((_, h)) = heading.as_mut() {
                    *h += &s;
                }
            }
            Event::Code(s) => {
                if let Some(c) = cell.as_mut() {
                    c.text += &format!("`{s}`");
                    c.code.push(s.to_string());
                } else if let Some((_, h)) = heading.as_mut() {
                    *h += &format!("`{s}`");
                }
            }
            Event::SoftBreak | Event::HardBreak => {
                if let Some((_, h)) = heading.as_mut() {
                    *h += " ";
                }
            }
            _ => {}
        }
    }
    out
}
