//! A builder of small synthetic ROS1 bags (format v2.0) with `/tf` messages, for tests.

use std::io::Write;

/// One `name=value` header field.
pub fn field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut f = ((name.len() + 1 + value.len()) as u32)
        .to_le_bytes()
        .to_vec();
    f.extend_from_slice(name.as_bytes());
    f.push(b'=');
    f.extend_from_slice(value);
    f
}

/// One record: header length, header fields, data length, data.
pub fn record(header_fields: &[Vec<u8>], data: &[u8]) -> Vec<u8> {
    let header: Vec<u8> = header_fields.concat();
    let mut r = (header.len() as u32).to_le_bytes().to_vec();
    r.extend_from_slice(&header);
    r.extend_from_slice(&(data.len() as u32).to_le_bytes());
    r.extend_from_slice(data);
    r
}

/// A serialized ROS string.
pub fn ros_string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(s.as_bytes());
    b
}

/// (sec, nsec, parent, child, translation, yaw) → one serialized TransformStamped.
pub fn transform(sec: u32, nsec: u32, parent: &str, child: &str, t: [f64; 3], yaw: f64) -> Vec<u8> {
    let mut b = 7u32.to_le_bytes().to_vec();
    b.extend_from_slice(&sec.to_le_bytes());
    b.extend_from_slice(&nsec.to_le_bytes());
    b.extend(ros_string(parent));
    b.extend(ros_string(child));
    for v in t {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()] {
        b.extend_from_slice(&f64::to_le_bytes(v));
    }
    b
}

/// A tf2_msgs/TFMessage holding `transforms`.
pub fn tf_message(transforms: &[Vec<u8>]) -> Vec<u8> {
    let mut b = (transforms.len() as u32).to_le_bytes().to_vec();
    b.extend(transforms.concat());
    b
}

/// A connection record for `topic` of type `ty`.
pub fn connection(id: u32, topic: &str, ty: &str) -> Vec<u8> {
    let data = [
        field("topic", topic.as_bytes()),
        field("type", ty.as_bytes()),
        field("md5sum", b"x"),
    ]
    .concat();
    record(
        &[
            field("op", &[7]),
            field("conn", &id.to_le_bytes()),
            field("topic", topic.as_bytes()),
        ],
        &data,
    )
}

/// A message-data record on connection `conn` received at `sec` s.
pub fn message(conn: u32, sec: u32, data: &[u8]) -> Vec<u8> {
    let mut time = sec.to_le_bytes().to_vec();
    time.extend_from_slice(&0u32.to_le_bytes());
    record(
        &[
            field("op", &[2]),
            field("conn", &conn.to_le_bytes()),
            field("time", &time),
        ],
        data,
    )
}

/// A whole bag: the bag header record, one chunk holding `inner` (connection and message
/// records) compressed with `compression` ("none", "bz2", "lz4"; anything else is stored as
/// named, for error tests), and an index section.
pub fn bag_with_chunk(compression: &str, inner: &[u8], conn_count: u32) -> Vec<u8> {
    let data = match compression {
        "none" => inner.to_vec(),
        "bz2" => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
            e.write_all(inner).unwrap();
            e.finish().unwrap()
        }
        "lz4" => {
            let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
            e.write_all(inner).unwrap();
            e.finish().unwrap()
        }
        other => other.as_bytes().to_vec(),
    };
    let mut bag = b"#ROSBAG V2.0\n".to_vec();
    let mut padding = vec![b' '; 4096 - 13 - 4 - 4];
    let bag_header_fields = [
        field("op", &[3]),
        field("index_pos", &0u64.to_le_bytes()),
        field("conn_count", &conn_count.to_le_bytes()),
        field("chunk_count", &1u32.to_le_bytes()),
    ];
    padding.truncate(padding.len() - bag_header_fields.concat().len());
    bag.extend(record(&bag_header_fields, &padding));
    bag.extend(record(
        &[
            field("op", &[5]),
            field("compression", compression.as_bytes()),
            field("size", &(inner.len() as u32).to_le_bytes()),
        ],
        &data,
    ));
    // Index section: connection records again, then an index record (skipped).
    bag.extend(connection(0, "/tf", "tf2_msgs/TFMessage"));
    bag.extend(record(
        &[field("op", &[4]), field("ver", &1u32.to_le_bytes())],
        &[],
    ));
    bag
}

/// An uncompressed bag whose `/tf` carries one pose per `(t_s, x_m, y_m)`: an identity
/// map → odom and an odom → base_footprint at (x, y), both stamped `t_s`.
pub fn pose_bag(poses: &[(f64, f64, f64)]) -> Vec<u8> {
    let mut inner = connection(0, "/tf", "tf2_msgs/TFMessage");
    for &(t_s, x, y) in poses {
        let sec = t_s.floor() as u32;
        let nsec = ((t_s - t_s.floor()) * 1e9).round().min(999_999_999.0) as u32;
        inner.extend(message(
            0,
            sec,
            &tf_message(&[
                transform(sec, nsec, "map", "odom", [0.0; 3], 0.0),
                transform(sec, nsec, "odom", "base_footprint", [x, y, 0.0], 0.0),
            ]),
        ));
    }
    bag_with_chunk("none", &inner, 1)
}
