//! The stream description of an AEDAT 4.0 file: the IOHeader's `infoNode` XML.
//!
//! Only the few elements DV writes are understood: nested `<node name="…">` elements and
//! `<attr key="…" type="…">value</attr>` leaves. Streams are the nodes whose name is an integer
//! (the stream id); their `typeIdentifier`, and the `sizeX`/`sizeY` of their `info` child, are
//! collected.

/// The kind of data a stream carries, from its `typeIdentifier`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StreamKind {
    /// `EVTS`: polarity events.
    Events,
    /// `FRME`: APS frames.
    Frames,
    /// `IMUS`: IMU samples.
    Imu,
    /// `TRIG`: trigger (external input) events.
    Triggers,
    /// Any other type; its packets are counted and skipped.
    Other,
}

impl StreamKind {
    /// The kind named by a DV type identifier.
    pub fn from_identifier(identifier: &str) -> Self {
        match identifier {
            "EVTS" => Self::Events,
            "FRME" => Self::Frames,
            "IMUS" => Self::Imu,
            "TRIG" => Self::Triggers,
            _ => Self::Other,
        }
    }
}

/// One stream declared by the file header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamInfo {
    /// Stream id used by the packet headers.
    pub id: i32,
    /// DV type identifier (`EVTS`, `FRME`, `IMUS`, `TRIG`, ...).
    pub type_identifier: String,
    /// Kind derived from the identifier.
    pub kind: StreamKind,
    /// Sensor width in pixels, when declared.
    pub size_x: Option<u32>,
    /// Sensor height in pixels, when declared.
    pub size_y: Option<u32>,
    /// Camera that produced the stream (e.g. `DAVIS346_00000002`), when declared.
    pub source: Option<String>,
}

/// The value of attribute `name="…"` inside the tag text `tag`.
fn tag_attribute<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let pattern = format!("{name}=\"");
    let start = tag.find(&pattern)? + pattern.len();
    let len = tag[start..].find('"')?;
    Some(&tag[start..start + len])
}

/// Streams declared in `xml`, in document order; an error names what is malformed.
pub fn parse_streams(xml: &str) -> Result<Vec<StreamInfo>, String> {
    let mut streams: Vec<StreamInfo> = Vec::new();
    // Names of the open <node> elements, outermost first.
    let mut stack: Vec<&str> = Vec::new();
    let mut rest = xml;
    while let Some(open) = rest.find('<') {
        let after = &rest[open + 1..];
        let close = after.find('>').ok_or("unterminated tag")?;
        let tag = &after[..close];
        rest = &after[close + 1..];
        if tag.starts_with("/node") {
            stack.pop().ok_or("</node> without <node>")?;
        } else if tag.starts_with("node") {
            if !tag.ends_with('/') {
                stack.push(tag_attribute(tag, "name").unwrap_or(""));
            }
        } else if tag.starts_with("attr") && !tag.ends_with('/') {
            let end = rest.find("</attr>").ok_or("<attr> without </attr>")?;
            let value = rest[..end].trim();
            rest = &rest[end + "</attr>".len()..];
            let key = tag_attribute(tag, "key").unwrap_or("");
            let Some(id) = stack.iter().find_map(|n| n.parse::<i32>().ok()) else {
                continue;
            };
            let stream = match streams.iter().position(|s| s.id == id) {
                Some(i) => &mut streams[i],
                None => {
                    streams.push(StreamInfo {
                        id,
                        type_identifier: String::new(),
                        kind: StreamKind::Other,
                        size_x: None,
                        size_y: None,
                        source: None,
                    });
                    streams.last_mut().ok_or("internal")?
                }
            };
            let number = || {
                value
                    .parse::<u32>()
                    .map_err(|_| format!("stream {id}: {key} = {value:?} is not a size"))
            };
            match key {
                "typeIdentifier" => {
                    stream.type_identifier = value.to_owned();
                    stream.kind = StreamKind::from_identifier(value);
                }
                "sizeX" => stream.size_x = Some(number()?),
                "sizeY" => stream.size_y = Some(number()?),
                "source" => stream.source = Some(value.to_owned()),
                _ => {}
            }
        }
    }
    Ok(streams)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_dv_info_node() {
        let xml = r#"<dv version="2.0">
    <node name="outInfo" path="/mainloop/Recorder/outInfo/">
        <node name="0" path="/mainloop/Recorder/outInfo/0/">
            <attr key="compression" type="string">LZ4</attr>
            <attr key="typeIdentifier" type="string">EVTS</attr>
            <node name="info" path="/mainloop/Recorder/outInfo/0/info/">
                <attr key="sizeX" type="int">346</attr>
                <attr key="sizeY" type="int">260</attr>
                <attr key="source" type="string">DAVIS346_00000002</attr>
            </node>
        </node>
        <node name="3" path="/x/3/">
            <attr key="typeIdentifier" type="string">TRIG</attr>
        </node>
    </node>
</dv>"#;
        let s = parse_streams(xml).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].id, 0);
        assert_eq!(s[0].kind, StreamKind::Events);
        assert_eq!((s[0].size_x, s[0].size_y), (Some(346), Some(260)));
        assert_eq!(s[0].source.as_deref(), Some("DAVIS346_00000002"));
        assert_eq!(
            (s[1].id, s[1].kind, s[1].size_x),
            (3, StreamKind::Triggers, None)
        );
    }

    #[test]
    fn malformed_xml_is_an_error() {
        assert!(parse_streams("<node name=\"0\"><attr key=\"sizeX\">x</attr>").is_err());
        assert!(parse_streams("<node name=\"0\"><attr key=\"a\">").is_err());
        assert!(parse_streams("</node>").is_err());
        assert!(parse_streams("<node").is_err());
    }
}
