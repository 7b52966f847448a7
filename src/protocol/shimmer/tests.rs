//! Codec tests: host and device sides against each other and the references.

use super::*;

/// xorshift64*: deterministic test randomness without a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn byte(&mut self) -> u8 {
        self.next() as u8
    }
}

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

const REF_INQUIRY: &str = "ff 02 40 00 00 00 00 00 09 01 00 01 02 0a 0b 0c 07 08 09";
const REF_DATA: &str = "00 c0 ff ff ff 07 fb ff 64 00 00 01 ff fe 01 2c 9c ff c8 00 d4 fe";

pub(super) fn ref_channels() -> Vec<ChannelId> {
    [0u8, 1, 2, 0x0a, 0x0b, 0x0c, 7, 8, 9]
        .iter()
        .map(|&i| ChannelId::from_u8(i).unwrap())
        .collect()
}

fn data_events(events: &[HostEvent]) -> Vec<DataPacket> {
    events
        .iter()
        .filter_map(|e| match e {
            HostEvent::Data(p) => Some(p.clone()),
            _ => None,
        })
        .collect()
}

fn push_chunked(dec: &mut HostDecoder, bytes: &[u8], rng: &mut Rng) -> Vec<HostEvent> {
    let mut events = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let n = (1 + rng.below(40) as usize).min(bytes.len() - at);
        events.extend(dec.push(&bytes[at..at + n]));
        at += n;
    }
    events
}

#[test]
fn reference_inquiry_example_decodes() {
    let mut dec = HostDecoder::new();
    dec.expect(&HostCommand::Inquiry);
    let events = dec.push(&hex(REF_INQUIRY));
    assert_eq!(events.len(), 2);
    assert_eq!(events[0], HostEvent::Ack(Some(HostCommand::Inquiry)));
    let HostEvent::Inquiry(info) = &events[1] else {
        panic!("expected inquiry, got {:?}", events[1]);
    };
    assert_eq!(info.sampling_ticks, 64);
    assert_eq!(info.rate_hz, 512.0);
    assert_eq!(info.config_bytes, [0; 4]);
    assert_eq!(info.buffer_size, 1);
    assert_eq!(info.channels, ref_channels());
    assert_eq!(dec.stats().errors(), 0);
    assert_eq!(dec.pending().count(), 0);
}

#[test]
fn reference_data_packet_example_decodes_byte_by_byte() {
    let mut dec = HostDecoder::new();
    dec.expect(&HostCommand::Inquiry);
    dec.push(&hex(REF_INQUIRY));
    let mut events = Vec::new();
    for b in hex(REF_DATA) {
        events.extend(dec.push(&[b]));
    }
    // The last packet of a stream is released by the next byte, or by flush.
    assert!(events.is_empty());
    events.extend(dec.flush());
    let packets = data_events(&events);
    assert_eq!(packets.len(), 1);
    let p = &packets[0];
    assert_eq!(p.timestamp_ticks, 16_777_152);
    assert_eq!(p.raw, vec![2047, -5, 100, 1, -2, 300, -100, 200, -300]);
    let ch = ref_channels();
    assert_eq!(
        p.triplet(&ch, [ChannelId::MagX, ChannelId::MagY, ChannelId::MagZ]),
        Some([-100.0, 200.0, -300.0])
    );
    // And the device encoder produces exactly these bytes.
    assert_eq!(
        encode_data_packet(p.timestamp_ticks, &p.raw, &ch).unwrap(),
        hex(REF_DATA)
    );
    assert_eq!(dec.stats().errors(), 0);
}

#[test]
fn reference_inquiry_reencodes() {
    let info = InquiryInfo {
        sampling_ticks: 64,
        rate_hz: 512.0,
        config_bytes: [0; 4],
        channels: ref_channels(),
        buffer_size: 1,
    };
    let mut bytes = encode_ack();
    bytes.extend(encode_inquiry_response(&info).unwrap());
    assert_eq!(bytes, hex(REF_INQUIRY));
}

#[test]
fn firmware_byte_order_reads_mag_big_endian() {
    let ch = ref_channels();
    let raw = [2047, -5, 100, 1, -2, 300, -100, 200, -300];
    let fw = encode_data_packet_with(WireFormat::SHIMMER3_FIRMWARE, 5, &raw, &ch).unwrap();
    let py = encode_data_packet(5, &raw, &ch).unwrap();
    assert_eq!(fw[..16], py[..16]);
    assert_eq!(fw[16..], hex("ff 9c 00 c8 fe d4")[..]);
    let mut dec = HostDecoder::with_wire_format(WireFormat::SHIMMER3_FIRMWARE);
    dec.set_stream_layout(ch.clone(), 64);
    dec.push(&fw);
    assert_eq!(data_events(&dec.flush())[0].raw, raw.to_vec());
    // Read with the other convention the same bytes give different numbers.
    let mut wrong = HostDecoder::new();
    wrong.set_stream_layout(ch, 64);
    wrong.push(&fw);
    assert_ne!(data_events(&wrong.flush())[0].raw, raw.to_vec());
}

#[test]
fn command_encodings() {
    use HostCommand::*;
    let cases: [(HostCommand, &[u8]); 11] = [
        (Inquiry, &[0x01]),
        (GetSamplingRate, &[0x03]),
        (SetSamplingRate { ticks: 64 }, &[0x05, 0x40, 0x00]),
        (SetSamplingRate { ticks: 0x1234 }, &[0x05, 0x34, 0x12]),
        (StartStreaming, &[0x07]),
        (StopStreaming, &[0x20]),
        (SetSensors { bits: 0x04_20E0 }, &[0x08, 0xE0, 0x20, 0x04]),
        (GetFirmwareVersion, &[0x2E]),
        (GetStatus, &[0x72]),
        (EnableStatusAck(false), &[0xA3, 0x00]),
        (Dummy, &[0x96]),
    ];
    for (cmd, bytes) in cases {
        assert_eq!(cmd.encode(), bytes, "{cmd:?}");
    }
    assert_eq!(EnableStatusAck(true).encode(), [0xA3, 0x01]);
    // Bits above the 3-byte field are not sent.
    assert_eq!(
        SetSensors { bits: 0xFF00_0080 }.encode(),
        [0x08, 0x80, 0, 0]
    );
    assert_eq!(
        SetSensors {
            bits: sensor_bits::ACCEL_LN | sensor_bits::BATTERY | sensor_bits::PRESSURE
        }
        .encode(),
        [0x08, 0x80, 0x20, 0x04]
    );
}

#[test]
fn sampling_ticks_rounding_and_clamping() {
    assert_eq!(sampling_ticks(512.0), 64);
    assert_eq!(sampling_ticks(51.2), 640);
    assert_eq!(sampling_ticks(1024.0), 32);
    assert_eq!(sampling_ticks(100.0), 328); // 327.68 rounds up
    assert_eq!(sampling_ticks(1e9), 1);
    assert_eq!(sampling_ticks(0.1), u16::MAX);
    assert_eq!(sampling_ticks(0.0), u16::MAX);
    assert_eq!(sampling_ticks(f64::NAN), u16::MAX);
    assert_eq!(sampling_rate_hz(64), 512.0);
    assert_eq!(sampling_rate_hz(0), 0.0);
    assert_eq!(
        HostCommand::set_sampling_rate_hz(512.0),
        HostCommand::SetSamplingRate { ticks: 64 }
    );
}

fn all_commands() -> Vec<HostCommand> {
    use HostCommand::*;
    vec![
        Inquiry,
        GetSamplingRate,
        SetSamplingRate { ticks: 0xFFFF },
        SetSamplingRate { ticks: 1 },
        StartStreaming,
        StopStreaming,
        SetSensors { bits: 0x00AB_CDEF },
        SetSensors { bits: 0 },
        GetFirmwareVersion,
        GetStatus,
        EnableStatusAck(true),
        EnableStatusAck(false),
        Dummy,
    ]
}

#[test]
fn device_decoder_round_trip_any_chunking() {
    let cmds = all_commands();
    let bytes: Vec<u8> = cmds.iter().flat_map(|c| c.encode()).collect();
    let mut rng = Rng(7);
    for _ in 0..50 {
        let mut dec = DeviceDecoder::new();
        let mut out = Vec::new();
        let mut at = 0;
        while at < bytes.len() {
            let n = (1 + rng.below(5) as usize).min(bytes.len() - at);
            out.extend(dec.push(&bytes[at..at + n]));
            at += n;
        }
        assert_eq!(out, cmds);
        assert_eq!(dec.stats().unknown_bytes, 0);
        assert_eq!(dec.stats().commands, cmds.len() as u64);
    }
}

#[test]
fn device_decoder_counts_unknown_bytes_and_truncation() {
    let mut dec = DeviceDecoder::new();
    let out = dec.push(&[0x42, 0x01, 0xEE, 0xEF, 0x07, 0x05, 0x40]);
    assert_eq!(out, vec![HostCommand::Inquiry, HostCommand::StartStreaming]);
    assert_eq!(dec.stats().unknown_bytes, 3);
    dec.flush();
    assert_eq!(dec.stats().truncated_commands, 1);
    assert_eq!(dec.push(&[0x20]), vec![HostCommand::StopStreaming]);
}

#[test]
fn device_decoder_never_panics_on_random_input() {
    let mut rng = Rng(99);
    let mut dec = DeviceDecoder::new();
    for _ in 0..2000 {
        let len = rng.below(64) as usize;
        let bytes: Vec<u8> = (0..len).map(|_| rng.byte()).collect();
        let _ = dec.push(&bytes);
    }
    assert!(dec.stats().unknown_bytes > 0);
}

/// Raw values for a channel list, inside each channel's range.
fn sample_values(channels: &[ChannelId], wire: WireFormat, rng: &mut Rng) -> Vec<i32> {
    channels
        .iter()
        .map(|c| {
            let (min, max) = c.encoding(wire).range();
            (min + rng.below((max - min + 1) as u64) as i64) as i32
        })
        .collect()
}

#[test]
fn every_channel_round_trips_including_extremes() {
    for wire in [WireFormat::PYSHIMMER, WireFormat::SHIMMER3_FIRMWARE] {
        let channels = ChannelId::ALL.to_vec();
        let mut dec = HostDecoder::with_wire_format(wire);
        dec.set_stream_layout(channels.clone(), 64);
        let mut rng = Rng(3);
        let mut expected = Vec::new();
        let mut bytes = Vec::new();
        for k in 0..20u32 {
            let values: Vec<i32> = match k {
                0 => channels
                    .iter()
                    .map(|c| c.encoding(wire).range().0 as i32)
                    .collect(),
                1 => channels
                    .iter()
                    .map(|c| c.encoding(wire).range().1 as i32)
                    .collect(),
                _ => sample_values(&channels, wire, &mut rng),
            };
            let ts = 100 + 64 * k;
            bytes.extend(encode_data_packet_with(wire, ts, &values, &channels).unwrap());
            expected.push(DataPacket {
                timestamp_ticks: ts,
                raw: values,
            });
        }
        let mut events = dec.push(&bytes);
        events.extend(dec.flush());
        assert_eq!(data_events(&events), expected);
        assert_eq!(dec.stats().errors(), 0);
    }
}

#[test]
fn channel_ids_map_both_ways() {
    for (i, c) in ChannelId::ALL.iter().enumerate() {
        assert_eq!(c.id() as usize, i);
        assert_eq!(ChannelId::from_u8(i as u8), Some(*c));
    }
    assert_eq!(ChannelId::from_u8(0x29), None);
    assert_eq!(ChannelId::from_u8(0xFF), None);
}

#[test]
fn encode_data_packet_errors() {
    let ch = [ChannelId::GyroX, ChannelId::ExtAdcA7];
    assert_eq!(
        encode_data_packet(0, &[1], &ch),
        Err(EncodeError::LengthMismatch {
            values: 1,
            channels: 2
        })
    );
    assert_eq!(
        encode_data_packet(0, &[40_000, 0], &ch),
        Err(EncodeError::ValueOutOfRange {
            channel: ChannelId::GyroX,
            value: 40_000
        })
    );
    assert!(encode_data_packet(0, &[0, -1], &ch).is_err());
    assert!(encode_data_packet(0, &[0, 65_535], &ch).is_ok());
    // Timestamps keep only their low 24 bits.
    assert_eq!(
        encode_data_packet(0x0123_4567, &[], &[]).unwrap(),
        [0x00, 0x67, 0x45, 0x23]
    );
}

/// A simulated session: device replies from DeviceConfig, host decodes them.
#[test]
fn device_replies_decode_on_host_with_data_before_stop_ack() {
    let mut device = DeviceConfig::default();
    let mut host = HostDecoder::new();
    let mut dev_dec = DeviceDecoder::new();
    let mut wire_to_host = Vec::new();

    let script = [
        HostCommand::GetFirmwareVersion,
        HostCommand::EnableStatusAck(false),
        HostCommand::SetSensors {
            bits: sensor_bits::ACCEL_LN | sensor_bits::GYRO | sensor_bits::MAG,
        },
        HostCommand::set_sampling_rate_hz(512.0),
        HostCommand::GetSamplingRate,
        HostCommand::Inquiry,
        HostCommand::GetStatus,
        HostCommand::StartStreaming,
    ];
    for cmd in &script {
        host.expect(cmd);
        for c in dev_dec.push(&cmd.encode()) {
            device.apply(&c);
            wire_to_host.extend(device.reply(&c));
        }
    }
    let mut rng = Rng(11);
    let mut sent = Vec::new();
    for k in 0..10u32 {
        let values = sample_values(&device.channels, device.wire, &mut rng);
        let ts = 1000 + k * u32::from(device.sampling_ticks);
        wire_to_host.extend(device.encode_data_packet(ts, &values).unwrap());
        sent.push(values);
    }
    // Stop: two packets still in flight before the ACK.
    let stop = HostCommand::StopStreaming;
    host.expect(&stop);
    for k in 10..12u32 {
        let values = sample_values(&device.channels, device.wire, &mut rng);
        let ts = 1000 + k * 64;
        wire_to_host.extend(device.encode_data_packet(ts, &values).unwrap());
        sent.push(values);
    }
    device.apply(&stop);
    wire_to_host.extend(device.reply(&stop));
    wire_to_host.extend(device.unsolicited_status());

    let events = push_chunked(&mut host, &wire_to_host, &mut rng);
    let acks: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            HostEvent::Ack(c) => Some(c.unwrap()),
            _ => None,
        })
        .collect();
    let mut all = script.to_vec();
    all.push(stop);
    assert_eq!(acks, all);
    assert!(events.contains(&HostEvent::FirmwareVersion(device.firmware)));
    assert!(events.contains(&HostEvent::SamplingRate(64)));
    // GetStatus was sent before StartStreaming.
    assert!(events.contains(&HostEvent::Status(status_bits::RTC_SET)));
    assert_eq!(
        events.last(),
        Some(&HostEvent::InStreamStatus(status_bits::RTC_SET))
    );
    let inquiry = events
        .iter()
        .find_map(|e| match e {
            HostEvent::Inquiry(i) => Some(i.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(inquiry, device.inquiry_info());
    assert_eq!(inquiry.sensor_ranges().mag, Some(MagGain::Ga1p3));
    let got: Vec<_> = data_events(&events).into_iter().map(|p| p.raw).collect();
    assert_eq!(got, sent);
    // The stop ACK comes after the last data packet.
    let last_data = events.iter().rposition(|e| matches!(e, HostEvent::Data(_)));
    let stop_ack = events.iter().position(|e| *e == HostEvent::Ack(Some(stop)));
    assert!(last_data < stop_ack);
    assert_eq!(host.stats().errors(), 0, "{:?}", host.stats());
    assert_eq!(host.pending().count(), 0);
}

#[test]
fn firmware_profile_device_lists_mag_xzy_and_host_follows() {
    let mut device = DeviceConfig {
        wire: WireFormat::SHIMMER3_FIRMWARE,
        ..DeviceConfig::default()
    };
    device.apply(&HostCommand::SetSensors {
        bits: sensor_bits::MAG | sensor_bits::ACCEL_WR,
    });
    use ChannelId::*;
    assert_eq!(
        device.channels,
        vec![AccelWrX, AccelWrY, AccelWrZ, MagX, MagZ, MagY]
    );
    let mut host = HostDecoder::with_wire_format(WireFormat::SHIMMER3_FIRMWARE);
    host.expect(&HostCommand::Inquiry);
    let mut bytes = device.reply(&HostCommand::Inquiry);
    // Values in wire order: X, Z, Y.
    bytes.extend(
        device
            .encode_data_packet(0, &[1, 2, 3, 10, 30, 20])
            .unwrap(),
    );
    let mut events = host.push(&bytes);
    events.extend(host.flush());
    let p = &data_events(&events)[0];
    let ch = host.channels().unwrap();
    assert_eq!(p.triplet(ch, [MagX, MagY, MagZ]), Some([10.0, 20.0, 30.0]));
}

#[test]
fn channels_for_sensors_order() {
    use ChannelId::*;
    let bits = sensor_bits::MAG
        | sensor_bits::ACCEL_WR
        | sensor_bits::GYRO
        | sensor_bits::BATTERY
        | sensor_bits::ACCEL_LN
        | sensor_bits::PRESSURE
        | sensor_bits::GSR;
    assert_eq!(
        channels_for_sensors(bits, WireFormat::PYSHIMMER),
        vec![
            AccelLnX,
            AccelLnY,
            AccelLnZ,
            VBatt,
            GsrRaw,
            GyroX,
            GyroY,
            GyroZ,
            AccelWrX,
            AccelWrY,
            AccelWrZ,
            MagX,
            MagY,
            MagZ,
            TemperatureBmp,
            PressureBmp
        ]
    );
    let exg = channels_for_sensors(
        sensor_bits::EXG1_24BIT | sensor_bits::EXG1_16BIT,
        WireFormat::PYSHIMMER,
    );
    assert_eq!(exg.iter().filter(|&&c| c == Exg1Status).count(), 1);
    assert!(channels_for_sensors(0, WireFormat::PYSHIMMER).is_empty());
}

#[test]
fn set_sensors_ack_invalidates_layout_and_start_resets_timeline() {
    let mut dec = HostDecoder::new();
    dec.set_stream_layout(ref_channels(), 64);
    let raw = [0; 9];
    let ch = ref_channels();
    let mut bytes = encode_data_packet(1000, &raw, &ch).unwrap();
    dec.push(&bytes);
    // A new stream starting at an unrelated timestamp is accepted after its ACK.
    dec.expect(&HostCommand::StartStreaming);
    bytes = encode_ack();
    bytes.extend(encode_data_packet(9_000_000, &raw, &ch).unwrap());
    assert_eq!(data_events(&dec.push(&bytes)).len(), 1); // the first, released
    dec.expect(&HostCommand::SetSensors { bits: 0 });
    assert_eq!(data_events(&dec.push(&encode_ack())).len(), 1);
    assert_eq!(dec.stats().implausible_packets, 0);
    assert_eq!(dec.channels(), None);
    let events = dec.push(&encode_data_packet(9_000_064, &raw, &ch).unwrap());
    assert!(data_events(&events).is_empty());
    assert!(dec.stats().unexpected_bytes > 0);
}

#[test]
fn unknown_channel_ids_in_inquiry_are_counted_not_used() {
    let mut dec = HostDecoder::new();
    dec.expect(&HostCommand::Inquiry);
    // n = 3 with ids 00, 7F, 01
    let events = dec.push(&hex("ff 02 40 00 00 00 00 00 03 01 00 7f 01"));
    assert_eq!(events, vec![HostEvent::Ack(Some(HostCommand::Inquiry))]);
    assert_eq!(dec.stats().unknown_channel_ids, 1);
    assert_eq!(dec.stats().invalid_responses, 1);
    assert_eq!(dec.channels(), None);
    // The inquiry stays pending; a good one is still taken.
    let events = dec.push(&hex(&REF_INQUIRY[3..]));
    assert!(matches!(events.last(), Some(HostEvent::Inquiry(_))));
    assert_eq!(dec.pending().count(), 0);
}

#[test]
fn nack_and_unsolicited_ack() {
    let mut dec = HostDecoder::new();
    dec.expect(&HostCommand::Dummy);
    let events = dec.push(&[NACK_COMMAND_PROCESSED, ACK_COMMAND_PROCESSED]);
    assert_eq!(
        events,
        vec![
            HostEvent::Nack(Some(HostCommand::Dummy)),
            HostEvent::Ack(None)
        ]
    );
    assert_eq!(dec.stats().nacks, 1);
    assert_eq!(dec.stats().unsolicited_acks, 1);
}

#[test]
fn response_without_ack_and_abandoned_command() {
    let mut dec = HostDecoder::new();
    dec.expect(&HostCommand::GetStatus);
    dec.expect(&HostCommand::GetSamplingRate);
    // The status reply is lost entirely; the sampling-rate reply loses its ACK.
    let events = dec.push(&encode_sampling_rate_response(640));
    assert_eq!(events, vec![HostEvent::SamplingRate(640)]);
    assert_eq!(dec.stats().missing_acks, 1);
    assert_eq!(dec.stats().abandoned_commands, 1);
    assert_eq!(dec.sampling_ticks(), 640);
    // Responses nobody asked for are just bytes.
    dec.push(&encode_sampling_rate_response(64));
    assert_eq!(dec.stats().unexpected_bytes, 3);
}

#[test]
fn flush_counts_truncated_frames() {
    let mut dec = HostDecoder::new();
    dec.expect(&HostCommand::Inquiry);
    let inquiry = hex(REF_INQUIRY);
    assert_eq!(dec.push(&inquiry[..10]).len(), 1); // only the ACK
    let events = dec.flush();
    assert!(events.is_empty());
    assert!(dec.stats().truncated_responses >= 1);
    // Nothing is left over.
    let _ = dec.flush();
    let before = *dec.stats();
    assert!(dec.flush().is_empty());
    assert_eq!(*dec.stats(), before);
}

#[test]
fn false_packet_start_is_rejected_and_stream_resyncs() {
    let ch = ref_channels();
    let mut dec = HostDecoder::new();
    dec.set_stream_layout(ch.clone(), 64);
    let mut rng = Rng(5);
    let mut bytes = Vec::new();
    let mut expected = Vec::new();
    for k in 0..20u32 {
        if k == 10 {
            // Junk that looks like a packet start with a wild timestamp.
            bytes.extend([0x00, 0x12, 0x34, 0x56, 0x00, 0x00, 0x9A]);
        }
        let values = sample_values(&ch, WireFormat::PYSHIMMER, &mut rng);
        let ts = 5000 + 64 * k;
        bytes.extend(encode_data_packet(ts, &values, &ch).unwrap());
        expected.push(DataPacket {
            timestamp_ticks: ts,
            raw: values,
        });
    }
    let mut events = push_chunked(&mut dec, &bytes, &mut rng);
    events.extend(dec.flush());
    let got = data_events(&events);
    assert_eq!(got, expected);
    assert!(dec.stats().implausible_packets >= 1);
    assert_eq!(dec.stats().skipped_bytes, 7);
}

#[test]
fn real_timestamp_jump_is_confirmed_by_next_packet() {
    let ch = ref_channels();
    let mut dec = HostDecoder::new();
    dec.set_stream_layout(ch.clone(), 64);
    let raw = [7; 9];
    let mut bytes = Vec::new();
    let timestamps = [100, 164, 228, 500_000, 500_064, 500_128];
    for ts in timestamps {
        bytes.extend(encode_data_packet(ts, &raw, &ch).unwrap());
    }
    let mut events = dec.push(&bytes);
    events.extend(dec.flush());
    let got: Vec<u32> = data_events(&events)
        .iter()
        .map(|p| p.timestamp_ticks)
        .collect();
    assert_eq!(got, timestamps);
    assert_eq!(dec.stats().timestamp_discontinuities, 1);
    assert_eq!(dec.stats().errors(), 0);
    // A few lost packets are within tolerance, across the 24-bit rollover too.
    let mut dec = HostDecoder::new();
    dec.set_stream_layout(ch.clone(), 64);
    let mut bytes = encode_data_packet(TIMESTAMP_MODULUS - 64, &raw, &ch).unwrap();
    bytes.extend(encode_data_packet(64 * 4, &raw, &ch).unwrap());
    let mut events = dec.push(&bytes);
    events.extend(dec.flush());
    assert_eq!(data_events(&events).len(), 2);
    assert_eq!(dec.stats().timestamp_discontinuities, 0);
}

#[test]
fn random_bytes_never_panic_and_errors_are_counted() {
    let mut rng = Rng(0x5EED);
    let mut total_errors = 0;
    for round in 0..3000 {
        let mut dec = HostDecoder::new();
        // Vary the state: with or without layout, with pending commands.
        if round % 3 != 0 {
            dec.set_stream_layout(ref_channels(), (1 + rng.below(700)) as u16);
        }
        for cmd in all_commands().iter().take(rng.below(6) as usize) {
            dec.expect(cmd);
        }
        let len = rng.below(300) as usize;
        let bytes: Vec<u8> = (0..len)
            .map(|_| match rng.below(8) {
                // Bias towards meaningful bytes to reach deeper states.
                0 => 0x00,
                1 => 0xFF,
                2 => [0x02, 0x04, 0x2F, 0x8A, 0x71, 0xFE][rng.below(6) as usize],
                _ => rng.byte(),
            })
            .collect();
        let _ = push_chunked(&mut dec, &bytes, &mut rng);
        let _ = dec.flush();
        let s = dec.stats();
        assert_eq!(s.bytes_in, len as u64);
        total_errors += s.errors();
    }
    assert!(total_errors > 0);
}

#[test]
fn corrupted_stream_recovers_good_packets() {
    let mut rng = Rng(0xC0FFEE);
    let ch = ref_channels();
    let mut dec = HostDecoder::new();
    dec.expect(&HostCommand::Inquiry);
    dec.expect(&HostCommand::StartStreaming);
    let mut clean = hex(REF_INQUIRY);
    clean.extend(encode_ack());
    let header_len = clean.len();
    let n = 3000u32;
    let mut expected = Vec::new();
    for k in 0..n {
        let values = sample_values(&ch, WireFormat::PYSHIMMER, &mut rng);
        // Start near the rollover so the check runs across it.
        let ts = (TIMESTAMP_MODULUS - 64 * 1000 + 64 * k) & TIMESTAMP_MASK;
        clean.extend(encode_data_packet(ts, &values, &ch).unwrap());
        expected.push(DataPacket {
            timestamp_ticks: ts,
            raw: values,
        });
    }
    // Corrupt ~0.5% of the bytes (flip, drop, insert) in the first 80% of the data.
    let packet_len = 22;
    let corrupt_end = header_len + (clean.len() - header_len) * 8 / 10;
    let mut corrupted = clean[..header_len].to_vec();
    let mut corruptions = 0;
    let mut touched = vec![false; n as usize];
    for (i, &b) in clean.iter().enumerate().skip(header_len) {
        if i < corrupt_end && rng.below(200) == 0 {
            corruptions += 1;
            touched[(i - header_len) / packet_len] = true;
            match rng.below(3) {
                0 => corrupted.push(b ^ (1 << rng.below(8))),
                1 => {}
                _ => {
                    corrupted.push(b);
                    corrupted.push(rng.byte());
                }
            }
        } else {
            corrupted.push(b);
        }
    }
    assert!(corruptions > 50);
    let mut events = push_chunked(&mut dec, &corrupted, &mut rng);
    events.extend(dec.flush());
    let got = data_events(&events);
    let stats = *dec.stats();
    assert!(stats.errors() > 0);
    // Packets the corruption did not touch come back exactly.
    let untouched: Vec<&DataPacket> = expected
        .iter()
        .zip(&touched)
        .filter(|(_, t)| !**t)
        .map(|(p, _)| p)
        .collect();
    let recovered = untouched.iter().filter(|p| got.contains(p)).count();
    assert!(
        recovered as f64 >= 0.99 * untouched.len() as f64,
        "{recovered} of {} untouched packets recovered; {stats:?}",
        untouched.len()
    );
    let exact = got.iter().filter(|p| expected.contains(p)).count();
    // Garbage accepted as data stays rare.
    let bogus = got.len() - exact;
    assert!(
        bogus < corruptions,
        "{bogus} bogus packets for {corruptions} corruptions"
    );
    // After the corrupted region every packet comes back.
    let tail = &expected[(n as usize) * 85 / 100..];
    for p in tail {
        assert!(got.contains(p), "lost clean packet {}", p.timestamp_ticks);
    }
}

#[test]
fn unwrapper_across_rollover_at_512_hz() {
    let period = 64u32;
    let start = TIMESTAMP_MODULUS - 5 * TICKS_PER_SECOND;
    let mut u = TimestampUnwrapper::new();
    let mut prev: Option<u64> = None;
    let n = 20 * 512;
    for k in 0..n {
        let raw = (start + k * period) & TIMESTAMP_MASK;
        let t = u.unwrap_ticks(raw);
        if let Some(p) = prev {
            assert_eq!(t - p, u64::from(period), "at sample {k}");
        }
        prev = Some(t);
    }
    assert_eq!(
        prev.unwrap(),
        u64::from(start) + u64::from((n - 1) * period)
    );
    assert!(prev.unwrap() > u64::from(TIMESTAMP_MODULUS));
}

#[test]
fn unwrapper_tolerates_backward_jitter() {
    let period = 64i64;
    let start = i64::from(TIMESTAMP_MODULUS) - 5 * 32768;
    let mut rng = Rng(21);
    let mut u = TimestampUnwrapper::new();
    let mut prev = None;
    for k in 0..(20 * 512) {
        let jitter = rng.below(7) as i64 - 3; // -3..=3 ticks, backwards steps included
        let true_ticks = start + k * period;
        let raw = ((true_ticks + jitter) as u64 as u32) & TIMESTAMP_MASK;
        let t = u.unwrap_ticks(raw);
        // Never a false wrap: the output tracks the true time within the jitter.
        assert!(
            (t as i64 - true_ticks).abs() <= 3,
            "k {k}: {t} vs {true_ticks}"
        );
        if let Some(p) = prev {
            assert!(t >= p);
            assert!(t - p <= (period + 6) as u64);
        }
        prev = Some(t);
    }
    // A raw step straight backwards does not move the output.
    let mut u = TimestampUnwrapper::new();
    assert_eq!(u.unwrap_ticks(10), 10);
    assert_eq!(u.unwrap_ticks(5), 10);
    assert_eq!(u.unwrap_ticks(20), 20);
    assert_eq!(u.unwrap_ticks(TIMESTAMP_MODULUS - 1), 20);
    u.reset();
    assert_eq!(
        u.unwrap_ticks(TIMESTAMP_MODULUS - 1),
        u64::from(TIMESTAMP_MODULUS - 1)
    );
    assert_eq!(u.unwrap_ticks(3), u64::from(TIMESTAMP_MODULUS) + 3);
}

#[test]
fn timestamps_are_placed_near_the_reference() {
    let m = u64::from(TIMESTAMP_MODULUS);
    assert_eq!(place_timestamp(5, None), 5);
    // Across the rollover, forward and back.
    assert_eq!(place_timestamp(36, Some(m - 28)), m + 36);
    assert_eq!(place_timestamp((m - 28) as u32, Some(m + 36)), m - 28);
    // 700 s after a reference (more than one wrap), estimated 5 ms early.
    let truth = m - 100 + 700 * 32_768;
    assert_eq!(
        place_timestamp((truth % m) as u32, Some(truth - 160)),
        truth
    );
}
