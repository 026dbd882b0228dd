//! A small MCAP file with lz4 chunks on `/rail/profile`, written by the mcap
//! crate (shared by the fuzz seeds and the hardening tests).

/// `chunk_size` None keeps the crate's default.
pub fn lz4_file(chunk_size: Option<u64>, messages: u32, schema: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut options = mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4));
    if let Some(size) = chunk_size {
        options = options.chunk_size(Some(size));
    }
    let mut w = options.create(std::io::Cursor::new(Vec::new())).unwrap();
    let schema = w.add_schema("s", "jsonschema", schema).unwrap();
    let channel = w
        .add_channel(schema, "/rail/profile", "json", &Default::default())
        .unwrap();
    for i in 0..messages {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: channel,
                sequence: i,
                log_time: i as u64,
                publish_time: i as u64,
            },
            payload,
        )
        .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}
