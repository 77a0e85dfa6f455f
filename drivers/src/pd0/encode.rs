//! PD0 ensemble encoder, used by the simulator to write DVL streams.
//!
//! Blocks are written in the order TRDI instruments use (fixed leader,
//! variable leader, velocity, correlation, echo intensity, percent good,
//! bottom track, then any raw blocks), with the optional tails each typed
//! block carries, so decoding the output gives back the same ensemble.

use super::parse::byte_sum;
use super::*;

fn put_u16(out: &mut Vec<u8>, v: u16) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put_i16(out: &mut Vec<u8>, v: i16) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn fixed_leader(fl: &FixedLeader) -> Vec<u8> {
    let mut b = Vec::with_capacity(64);
    put_u16(&mut b, ID_FIXED_LEADER);
    b.extend_from_slice(&[fl.firmware_version, fl.firmware_revision]);
    put_u16(&mut b, fl.system_config);
    b.extend_from_slice(&[fl.real_sim_flag, fl.lag_length, fl.beams, fl.cells]);
    put_u16(&mut b, fl.pings_per_ensemble);
    put_u16(&mut b, fl.cell_length_cm);
    put_u16(&mut b, fl.blank_after_transmit_cm);
    b.extend_from_slice(&[
        fl.profiling_mode,
        fl.low_correlation_threshold,
        fl.code_repetitions,
        fl.percent_good_min,
    ]);
    put_u16(&mut b, fl.error_velocity_max_mm_s);
    b.extend_from_slice(&fl.time_per_ping);
    b.push(fl.coord_transform);
    put_i16(&mut b, fl.heading_alignment_cdeg);
    put_i16(&mut b, fl.heading_bias_cdeg);
    b.extend_from_slice(&[fl.sensor_source, fl.sensors_available]);
    put_u16(&mut b, fl.bin1_distance_cm);
    put_u16(&mut b, fl.transmit_pulse_length_cm);
    b.extend_from_slice(&fl.reference_layer);
    b.extend_from_slice(&[fl.false_target_threshold, fl.spare]);
    put_u16(&mut b, fl.transmit_lag_distance_cm);
    b.extend_from_slice(&fl.cpu_board_serial);
    put_u16(&mut b, fl.system_bandwidth);
    b.extend_from_slice(&[fl.system_power, fl.spare2]);
    put_u32(&mut b, fl.serial_number);
    if let Some(angle) = fl.beam_angle_deg {
        b.push(angle);
        b.extend_from_slice(&fl.extra);
    }
    b
}

fn variable_leader(vl: &VariableLeader) -> Vec<u8> {
    let mut b = Vec::with_capacity(72);
    put_u16(&mut b, ID_VARIABLE_LEADER);
    put_u16(&mut b, (vl.ensemble_number & 0xffff) as u16);
    b.extend_from_slice(&vl.rtc);
    b.push(((vl.ensemble_number >> 16) & 0xff) as u8);
    put_u16(&mut b, vl.bit_result);
    put_u16(&mut b, vl.sound_speed_m_s);
    put_u16(&mut b, vl.transducer_depth_dm);
    put_u16(&mut b, vl.heading_cdeg);
    put_i16(&mut b, vl.pitch_cdeg);
    put_i16(&mut b, vl.roll_cdeg);
    put_u16(&mut b, vl.salinity_ppt);
    put_i16(&mut b, vl.temperature_cdeg_c);
    b.extend_from_slice(&vl.pre_ping_wait);
    b.extend_from_slice(&[vl.heading_sd_deg, vl.pitch_sd, vl.roll_sd]);
    b.extend_from_slice(&vl.adc);
    put_u32(&mut b, vl.error_status);
    put_u16(&mut b, vl.spare);
    put_u32(&mut b, vl.pressure_dapa);
    put_u32(&mut b, vl.pressure_variance_dapa);
    if let Some(y2k) = vl.rtc_y2k {
        b.push(vl.spare2);
        b.extend_from_slice(&y2k);
    }
    b.extend_from_slice(&vl.extra);
    b
}

fn bottom_track(bt: &BottomTrack) -> Vec<u8> {
    let mut b = Vec::with_capacity(88);
    put_u16(&mut b, ID_BOTTOM_TRACK);
    put_u16(&mut b, bt.pings_per_ensemble);
    put_u16(&mut b, bt.delay_before_reacquire);
    b.extend_from_slice(&[bt.correlation_min, bt.amplitude_min, bt.percent_good_min, bt.mode]);
    put_u16(&mut b, bt.error_velocity_max_mm_s);
    b.extend_from_slice(&bt.reserved);
    bt.range_lsw_cm.iter().for_each(|&v| put_u16(&mut b, v));
    bt.velocity_mm_s.iter().for_each(|&v| put_i16(&mut b, v));
    b.extend_from_slice(&bt.correlation);
    b.extend_from_slice(&bt.evaluation_amplitude);
    b.extend_from_slice(&bt.percent_good);
    put_u16(&mut b, bt.ref_layer_min_dm);
    put_u16(&mut b, bt.ref_layer_near_dm);
    put_u16(&mut b, bt.ref_layer_far_dm);
    bt.ref_velocity_mm_s.iter().for_each(|&v| put_i16(&mut b, v));
    b.extend_from_slice(&bt.ref_correlation);
    b.extend_from_slice(&bt.ref_intensity);
    b.extend_from_slice(&bt.ref_percent_good);
    put_u16(&mut b, bt.max_depth_dm);
    b.extend_from_slice(&bt.rssi_amplitude);
    b.push(bt.gain);
    if let Some(msb) = bt.range_msb {
        b.extend_from_slice(&msb);
    }
    b.extend_from_slice(&bt.extra);
    b
}

/// Encodes an ensemble with its header, offsets and checksum. `rx` and
/// `offset` are not part of the wire format and are ignored. Returns `None`
/// if the ensemble cannot be represented (over 65 535 bytes or more than
/// [`MAX_DATA_TYPES`] blocks).
pub fn encode_ensemble(e: &Ensemble) -> Option<Vec<u8>> {
    let mut blocks: Vec<Vec<u8>> = Vec::new();
    let raw = |r: &RawBlock| {
        let mut b = Vec::with_capacity(2 + r.data.len());
        put_u16(&mut b, r.id);
        b.extend_from_slice(&r.data);
        b
    };
    // An ensemble begins with its fixed leader, which a reader demands; one
    // too short to decode was kept raw and still goes first.
    let raw_leader = e
        .fixed_leader
        .is_none()
        .then(|| e.other_blocks.iter().position(|r| r.id == ID_FIXED_LEADER))
        .flatten();
    if let Some(fl) = &e.fixed_leader {
        blocks.push(fixed_leader(fl));
    } else if let Some(r) = raw_leader.and_then(|i| e.other_blocks.get(i)) {
        blocks.push(raw(r));
    }
    if let Some(vl) = &e.variable_leader {
        blocks.push(variable_leader(vl));
    }
    if let Some(v) = &e.velocity {
        let mut b = Vec::with_capacity(2 + 2 * v.values.len());
        put_u16(&mut b, ID_VELOCITY);
        v.values.iter().for_each(|&x| put_i16(&mut b, x));
        b.extend_from_slice(&v.extra);
        blocks.push(b);
    }
    for (id, cells) in [
        (ID_CORRELATION, &e.correlation),
        (ID_ECHO_INTENSITY, &e.echo_intensity),
        (ID_PERCENT_GOOD, &e.percent_good),
    ] {
        if let Some(c) = cells {
            let mut b = Vec::with_capacity(2 + c.values.len());
            put_u16(&mut b, id);
            b.extend_from_slice(&c.values);
            b.extend_from_slice(&c.extra);
            blocks.push(b);
        }
    }
    if let Some(bt) = &e.bottom_track {
        blocks.push(bottom_track(bt));
    }
    for (i, r) in e.other_blocks.iter().enumerate() {
        if Some(i) != raw_leader {
            blocks.push(raw(r));
        }
    }
    let ntypes = u8::try_from(blocks.len()).ok().filter(|&n| n > 0 && n <= MAX_DATA_TYPES)?;
    let header_len = 6 + 2 * blocks.len();
    let nbytes = header_len + blocks.iter().map(Vec::len).sum::<usize>();
    let nbytes16 = u16::try_from(nbytes).ok()?;
    let mut out = Vec::with_capacity(nbytes + 2);
    out.extend_from_slice(&SYNC);
    put_u16(&mut out, nbytes16);
    out.push(e.header_spare);
    out.push(ntypes);
    let mut at = header_len;
    for b in &blocks {
        put_u16(&mut out, u16::try_from(at).ok()?);
        at += b.len();
    }
    for b in &blocks {
        out.extend_from_slice(b);
    }
    let sum = byte_sum(&out);
    put_u16(&mut out, sum);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by fuzzing: a fixed leader too short to decode is kept raw,
    /// and was written after the variable leader, where no reader takes it.
    #[test]
    fn a_raw_fixed_leader_is_written_first_and_reads_back() {
        let e = Ensemble {
            variable_leader: Some(VariableLeader::default()),
            bottom_track: Some(BottomTrack::default()),
            other_blocks: vec![RawBlock { id: ID_FIXED_LEADER, data: vec![1, 2, 3] }],
            ..Default::default()
        };
        let with_leader = parse_ensemble(&encode_ensemble(&e).unwrap()).unwrap().0;
        assert_eq!(with_leader.fixed_leader, None);
        assert_eq!(with_leader.other_blocks, e.other_blocks);
        assert_eq!(with_leader.bottom_track, e.bottom_track);
    }
}
