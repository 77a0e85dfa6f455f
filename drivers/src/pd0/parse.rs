//! One ensemble from bytes: header checks, checksum, blocks sliced by their offsets.

use super::{
    BlockIssues, BottomTrack, Cells, Ensemble, FixedLeader, ID_BOTTOM_TRACK, ID_CORRELATION,
    ID_ECHO_INTENSITY, ID_FIXED_LEADER, ID_PERCENT_GOOD, ID_VARIABLE_LEADER, ID_VELOCITY,
    MAX_DATA_TYPES, Pd0Error, RawBlock, SYNC, VariableLeader,
};

fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes([*b.get(at)?, *b.get(at + 1)?]))
}
fn i16_at(b: &[u8], at: usize) -> Option<i16> {
    u16_at(b, at).map(|v| v as i16)
}
fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes([*b.get(at)?, *b.get(at + 1)?, *b.get(at + 2)?, *b.get(at + 3)?]))
}
fn u8_at(b: &[u8], at: usize) -> Option<u8> {
    b.get(at).copied()
}
fn arr<const N: usize>(b: &[u8], at: usize) -> Option<[u8; N]> {
    b.get(at..at + N)?.try_into().ok()
}
fn arr_u16<const N: usize>(b: &[u8], at: usize) -> Option<[u16; N]> {
    let mut out = [0u16; N];
    for (i, v) in out.iter_mut().enumerate() {
        *v = u16_at(b, at + 2 * i)?;
    }
    Some(out)
}
fn arr_i16<const N: usize>(b: &[u8], at: usize) -> Option<[i16; N]> {
    arr_u16::<N>(b, at).map(|a| a.map(|v| v as i16))
}
fn tail(b: &[u8], from: usize) -> Vec<u8> {
    b.get(from..).map(<[u8]>::to_vec).unwrap_or_default()
}

/// Shortest blocks decoded; past these lengths fields are optional.
pub const FIXED_LEADER_MIN: usize = 58;
pub const VARIABLE_LEADER_MIN: usize = 56;
pub const BOTTOM_TRACK_MIN: usize = 77;

fn parse_fixed_leader(b: &[u8]) -> Option<FixedLeader> {
    if b.len() < FIXED_LEADER_MIN {
        return None;
    }
    let beam_angle_deg = u8_at(b, 58);
    Some(FixedLeader {
        firmware_version: u8_at(b, 2)?,
        firmware_revision: u8_at(b, 3)?,
        system_config: u16_at(b, 4)?,
        real_sim_flag: u8_at(b, 6)?,
        lag_length: u8_at(b, 7)?,
        beams: u8_at(b, 8)?,
        cells: u8_at(b, 9)?,
        pings_per_ensemble: u16_at(b, 10)?,
        cell_length_cm: u16_at(b, 12)?,
        blank_after_transmit_cm: u16_at(b, 14)?,
        profiling_mode: u8_at(b, 16)?,
        low_correlation_threshold: u8_at(b, 17)?,
        code_repetitions: u8_at(b, 18)?,
        percent_good_min: u8_at(b, 19)?,
        error_velocity_max_mm_s: u16_at(b, 20)?,
        time_per_ping: arr(b, 22)?,
        coord_transform: u8_at(b, 25)?,
        heading_alignment_cdeg: i16_at(b, 26)?,
        heading_bias_cdeg: i16_at(b, 28)?,
        sensor_source: u8_at(b, 30)?,
        sensors_available: u8_at(b, 31)?,
        bin1_distance_cm: u16_at(b, 32)?,
        transmit_pulse_length_cm: u16_at(b, 34)?,
        reference_layer: arr(b, 36)?,
        false_target_threshold: u8_at(b, 38)?,
        spare: u8_at(b, 39)?,
        transmit_lag_distance_cm: u16_at(b, 40)?,
        cpu_board_serial: arr(b, 42)?,
        system_bandwidth: u16_at(b, 50)?,
        system_power: u8_at(b, 52)?,
        spare2: u8_at(b, 53)?,
        serial_number: u32_at(b, 54)?,
        beam_angle_deg,
        extra: tail(b, 59),
    })
}

fn parse_variable_leader(b: &[u8]) -> Option<VariableLeader> {
    if b.len() < VARIABLE_LEADER_MIN {
        return None;
    }
    let (rtc_y2k, spare2, extra) = match arr::<8>(b, 57) {
        Some(y2k) => (Some(y2k), u8_at(b, 56)?, tail(b, 65)),
        None => (None, 0, tail(b, 56)),
    };
    let ens_lsw = u16_at(b, 2)?;
    let ens_msb = u8_at(b, 11)?;
    Some(VariableLeader {
        ensemble_number: u32::from(ens_msb) << 16 | u32::from(ens_lsw),
        rtc: arr(b, 4)?,
        bit_result: u16_at(b, 12)?,
        sound_speed_m_s: u16_at(b, 14)?,
        transducer_depth_dm: u16_at(b, 16)?,
        heading_cdeg: u16_at(b, 18)?,
        pitch_cdeg: i16_at(b, 20)?,
        roll_cdeg: i16_at(b, 22)?,
        salinity_ppt: u16_at(b, 24)?,
        temperature_cdeg_c: i16_at(b, 26)?,
        pre_ping_wait: arr(b, 28)?,
        heading_sd_deg: u8_at(b, 31)?,
        pitch_sd: u8_at(b, 32)?,
        roll_sd: u8_at(b, 33)?,
        adc: arr(b, 34)?,
        error_status: u32_at(b, 42)?,
        spare: u16_at(b, 46)?,
        pressure_dapa: u32_at(b, 48)?,
        pressure_variance_dapa: u32_at(b, 52)?,
        spare2,
        rtc_y2k,
        extra,
    })
}

fn parse_bottom_track(b: &[u8]) -> Option<BottomTrack> {
    if b.len() < BOTTOM_TRACK_MIN {
        return None;
    }
    let (range_msb, extra) = match arr::<4>(b, 77) {
        Some(m) => (Some(m), tail(b, 81)),
        None => (None, tail(b, 77)),
    };
    Some(BottomTrack {
        pings_per_ensemble: u16_at(b, 2)?,
        delay_before_reacquire: u16_at(b, 4)?,
        correlation_min: u8_at(b, 6)?,
        amplitude_min: u8_at(b, 7)?,
        percent_good_min: u8_at(b, 8)?,
        mode: u8_at(b, 9)?,
        error_velocity_max_mm_s: u16_at(b, 10)?,
        reserved: arr(b, 12)?,
        range_lsw_cm: arr_u16(b, 16)?,
        velocity_mm_s: arr_i16(b, 24)?,
        correlation: arr(b, 32)?,
        evaluation_amplitude: arr(b, 36)?,
        percent_good: arr(b, 40)?,
        ref_layer_min_dm: u16_at(b, 44)?,
        ref_layer_near_dm: u16_at(b, 46)?,
        ref_layer_far_dm: u16_at(b, 48)?,
        ref_velocity_mm_s: arr_i16(b, 50)?,
        ref_correlation: arr(b, 58)?,
        ref_intensity: arr(b, 62)?,
        ref_percent_good: arr(b, 66)?,
        max_depth_dm: u16_at(b, 70)?,
        rssi_amplitude: arr(b, 72)?,
        gain: u8_at(b, 76)?,
        range_msb,
        extra,
    })
}

fn parse_cells_u8(b: &[u8], cells: usize, beams: usize) -> Option<Cells<u8>> {
    let n = cells.checked_mul(beams)?;
    Some(Cells { beams, values: b.get(2..2 + n)?.to_vec(), extra: tail(b, 2 + n) })
}

fn parse_cells_i16(b: &[u8], cells: usize, beams: usize) -> Option<Cells<i16>> {
    let n = cells.checked_mul(beams)?;
    let bytes = b.get(2..2 + 2 * n)?;
    let values =
        bytes.chunks_exact(2).map(|c| i16::from_le_bytes(c.try_into().unwrap_or([0, 0]))).collect();
    Some(Cells { beams, values, extra: tail(b, 2 + 2 * n) })
}

/// Header checks that make a `7F 7F` a candidate ensemble; needs the first
/// `6 + 2 * ntypes + 2` bytes. Returns (nbytes, offsets).
fn check_header(b: &[u8]) -> Result<Option<(usize, Vec<usize>)>, Pd0Error> {
    let (Some(nbytes), Some(&ntypes)) = (u16_at(b, 2), b.get(5)) else { return Ok(None) };
    let nbytes = usize::from(nbytes);
    if ntypes == 0 || ntypes > MAX_DATA_TYPES {
        return Err(Pd0Error::Header("data type count out of range"));
    }
    let header_len = 6 + 2 * usize::from(ntypes);
    if nbytes < header_len + 2 {
        return Err(Pd0Error::Header("byte count shorter than the header"));
    }
    if b.len() < header_len + 2 {
        return Ok(None);
    }
    let mut offsets = Vec::with_capacity(usize::from(ntypes));
    let mut prev = header_len - 1;
    for i in 0..usize::from(ntypes) {
        let off = usize::from(u16_at(b, 6 + 2 * i).unwrap_or(0));
        if off <= prev || off + 2 > nbytes {
            return Err(Pd0Error::Header("block offsets out of order or past the end"));
        }
        prev = off;
        offsets.push(off);
    }
    // Every TRDI ensemble begins with its fixed leader; demanding it keeps
    // a stray 7F 7F in garbage from holding up the stream.
    if offsets.first() != Some(&header_len) || u16_at(b, header_len) != Some(ID_FIXED_LEADER) {
        return Err(Pd0Error::Header("first block is not a fixed leader"));
    }
    Ok(Some((nbytes, offsets)))
}

/// Decodes one complete, checksum-verified ensemble (`bytes` = exactly the ensemble + checksum).
fn decode_blocks(bytes: &[u8], nbytes: usize, offsets: &[usize]) -> (Ensemble, BlockIssues) {
    let mut e =
        Ensemble { header_spare: bytes.get(4).copied().unwrap_or(0), ..Ensemble::default() };
    let mut issues = Vec::new();
    // Leaders first: the cell data needs the cell and beam counts.
    let mut blocks: Vec<(usize, u16, &[u8])> = Vec::with_capacity(offsets.len());
    for (i, &start) in offsets.iter().enumerate() {
        let end = offsets.get(i + 1).copied().unwrap_or(nbytes);
        let block = bytes.get(start..end).unwrap_or(&[]);
        blocks.push((start, u16_at(block, 0).unwrap_or(0), block));
    }
    let raw = |e: &mut Ensemble, id: u16, block: &[u8]| {
        e.other_blocks.push(RawBlock { id, data: block.get(2..).unwrap_or(&[]).to_vec() });
    };
    for &(at, id, block) in &blocks {
        let short = |what: &str, min: usize| Pd0Error::Block {
            id,
            at,
            reason: format!("{what} block is {} bytes, needs at least {min}", block.len()),
        };
        match id {
            ID_FIXED_LEADER if e.fixed_leader.is_none() => match parse_fixed_leader(block) {
                Some(fl) => e.fixed_leader = Some(fl),
                None => {
                    issues.push(short("fixed leader", FIXED_LEADER_MIN));
                    raw(&mut e, id, block);
                }
            },
            ID_VARIABLE_LEADER if e.variable_leader.is_none() => match parse_variable_leader(block)
            {
                Some(vl) => e.variable_leader = Some(vl),
                None => {
                    issues.push(short("variable leader", VARIABLE_LEADER_MIN));
                    raw(&mut e, id, block);
                }
            },
            ID_BOTTOM_TRACK if e.bottom_track.is_none() => match parse_bottom_track(block) {
                Some(bt) => e.bottom_track = Some(bt),
                None => {
                    issues.push(short("bottom track", BOTTOM_TRACK_MIN));
                    raw(&mut e, id, block);
                }
            },
            // A repeated leader or bottom track: keep it, do not overwrite.
            ID_FIXED_LEADER | ID_VARIABLE_LEADER | ID_BOTTOM_TRACK => raw(&mut e, id, block),
            _ => {}
        }
    }
    let dims = e.fixed_leader.as_ref().map(|fl| (usize::from(fl.cells), usize::from(fl.beams)));
    for &(at, id, block) in &blocks {
        let kind = match id {
            ID_VELOCITY => 0,
            ID_CORRELATION => 1,
            ID_ECHO_INTENSITY => 2,
            ID_PERCENT_GOOD => 3,
            ID_FIXED_LEADER | ID_VARIABLE_LEADER | ID_BOTTOM_TRACK => continue,
            _ => {
                raw(&mut e, id, block);
                continue;
            }
        };
        let Some((cells, beams)) = dims else {
            issues.push(Pd0Error::Block {
                id,
                at,
                reason: "no fixed leader to give cells and beams".into(),
            });
            raw(&mut e, id, block);
            continue;
        };
        let ok = match kind {
            0 if e.velocity.is_none() => {
                parse_cells_i16(block, cells, beams).map(|c| e.velocity = Some(c))
            }
            1 if e.correlation.is_none() => {
                parse_cells_u8(block, cells, beams).map(|c| e.correlation = Some(c))
            }
            2 if e.echo_intensity.is_none() => {
                parse_cells_u8(block, cells, beams).map(|c| e.echo_intensity = Some(c))
            }
            3 if e.percent_good.is_none() => {
                parse_cells_u8(block, cells, beams).map(|c| e.percent_good = Some(c))
            }
            _ => None,
        };
        if ok.is_none() {
            let per = if kind == 0 { 2 } else { 1 };
            issues.push(Pd0Error::Block {
                id,
                at,
                reason: format!(
                    "{} bytes, {cells} cells x {beams} beams need {} (or a repeated block)",
                    block.len(),
                    2 + per * cells * beams
                ),
            });
            raw(&mut e, id, block);
        }
    }
    (e, issues)
}

/// PD0's checksum: the low half of the byte sum the 7k scan also uses.
pub(super) fn byte_sum(b: &[u8]) -> u16 {
    crate::bytesum::sum_bytes(b) as u16
}

/// Decodes one ensemble at the start of `bytes` (which may hold more after it).
/// Returns the ensemble, its length with checksum, and block-level problems.
pub fn parse_ensemble(bytes: &[u8]) -> Result<(Ensemble, usize, BlockIssues), Pd0Error> {
    parse_ensemble_with(bytes, |n| byte_sum(bytes.get(..n).unwrap_or(&[])))
}

/// [`parse_ensemble`] with the checksum of `bytes[..n]` given by `sum(n)`:
/// the streaming decoder looks it up in its running sums, so a false
/// header claiming 64 KiB costs no more to reject than a short one.
pub(super) fn parse_ensemble_with(
    bytes: &[u8],
    sum: impl FnOnce(usize) -> u16,
) -> Result<(Ensemble, usize, BlockIssues), Pd0Error> {
    if bytes.get(..2) != Some(&SYNC[..]) {
        return Err(Pd0Error::Header("no 7F 7F header id"));
    }
    let (nbytes, offsets) =
        check_header(bytes)?.ok_or(Pd0Error::Truncated { have: bytes.len(), need: 8 })?;
    let total = nbytes + 2;
    let Some(ens) = bytes.get(..total) else {
        return Err(Pd0Error::Truncated { have: bytes.len(), need: total });
    };
    let computed = sum(nbytes);
    let stored = u16_at(ens, nbytes).unwrap_or(0);
    if computed != stored {
        return Err(Pd0Error::Checksum { computed, stored, len: total });
    }
    let (e, issues) = decode_blocks(ens, nbytes, &offsets);
    Ok((e, total, issues))
}

/// Block ids of an ensemble in file order, for inspection tools.
pub fn block_ids(bytes: &[u8]) -> Option<Vec<u16>> {
    let (_, offsets) = check_header(bytes).ok()??;
    offsets.iter().map(|&o| u16_at(bytes, o)).collect()
}
