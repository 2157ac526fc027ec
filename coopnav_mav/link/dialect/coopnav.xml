<?xml version="1.0"?>
<mavlink>
  <!-- coopnav: cooperative UAV/UGV navigation (raw GNSS, navigation solution, planner,
       lockstep handshake, simulator truth).  MAVLink 2 only (ids above 255).
       UWB ranges travel as development.xml's RANGING_BEACON (id 513), the radio's signal
       powers in COOPNAV_UWB_SIGNAL just before it.
       Message ids 44400-44499 are used by no dialect shipped with pymavlink
       (tests/unit/test_dialect.py scans them all).
       Time fields named t_gps are continuous GPS seconds since 1980-01-06 (no leap
       seconds), as double, so a receiver needs no leap-second table to use them. -->
  <include>development.xml</include>
  <version>1</version>
  <dialect>0</dialect>
  <enums>
    <enum name="COOPNAV_RECEIVER">
      <description>Which vehicle a GNSS receiver (or a truth record) belongs to.</description>
      <entry value="0" name="COOPNAV_RECEIVER_UAV">
        <description>The UAV (MAVLink system 1 in coopnav-sim).</description>
      </entry>
      <entry value="1" name="COOPNAV_RECEIVER_UGV">
        <description>The UGV (MAVLink system 2 in coopnav-sim).</description>
      </entry>
    </enum>
    <enum name="COOPNAV_GNSS_SYSTEM">
      <description>GNSS constellation of a satellite (RINEX system letters G, R, E, C).</description>
      <entry value="0" name="COOPNAV_GNSS_SYSTEM_GPS">
        <description>GPS (G).</description>
      </entry>
      <entry value="1" name="COOPNAV_GNSS_SYSTEM_GLONASS">
        <description>GLONASS (R).</description>
      </entry>
      <entry value="2" name="COOPNAV_GNSS_SYSTEM_GALILEO">
        <description>Galileo (E).</description>
      </entry>
      <entry value="3" name="COOPNAV_GNSS_SYSTEM_BEIDOU">
        <description>BeiDou (C).</description>
      </entry>
    </enum>
    <enum name="COOPNAV_OBS_FLAGS" bitmask="true">
      <description>Tracking state of one raw GNSS observation.</description>
      <entry value="1" name="COOPNAV_OBS_FLAGS_LOCK">
        <description>Carrier phase tracked continuously since the previous epoch.</description>
      </entry>
      <entry value="2" name="COOPNAV_OBS_FLAGS_SLIP">
        <description>A cycle slip or loss of lock was flagged at this epoch.</description>
      </entry>
    </enum>
    <enum name="COOPNAV_NAV_HEALTH" bitmask="true">
      <description>Health of the companion's navigation solution.</description>
      <entry value="1" name="COOPNAV_NAV_HEALTH_INITIALISED">
        <description>The filter is initialised.</description>
      </entry>
      <entry value="2" name="COOPNAV_NAV_HEALTH_GNSS_OK">
        <description>Enough satellites passed the innovation gates this epoch.</description>
      </entry>
      <entry value="4" name="COOPNAV_NAV_HEALTH_UWB_USED">
        <description>A UWB range was fused this epoch.</description>
      </entry>
      <entry value="8" name="COOPNAV_NAV_HEALTH_UWB_REJECTED">
        <description>A UWB range arrived and failed its innovation gate.</description>
      </entry>
      <entry value="16" name="COOPNAV_NAV_HEALTH_DEGRADED">
        <description>The solution is coasting or its covariance exceeds the configured limit.</description>
      </entry>
    </enum>
    <enum name="COOPNAV_PLANNER_STRATEGY">
      <description>How the UGV's next position is chosen.</description>
      <entry value="0" name="COOPNAV_PLANNER_STRATEGY_NONE">
        <description>The UGV is not moved (the paper's "none" case).</description>
      </entry>
      <entry value="1" name="COOPNAV_PLANNER_STRATEGY_GREEDY">
        <description>Greedy: best of the headings on a circle of one step.</description>
      </entry>
      <entry value="2" name="COOPNAV_PLANNER_STRATEGY_REGIONAL">
        <description>Regional: best cell of a grid centred on the UAV.</description>
      </entry>
      <entry value="3" name="COOPNAV_PLANNER_STRATEGY_FEASIBLE">
        <description>Feasible: the best position the UGV can reach within a horizon, inside the geofence and outside the keep-out zone.</description>
      </entry>
    </enum>
    <enum name="COOPNAV_PLANNER_FLAGS" bitmask="true">
      <description>Planner status flags.</description>
      <entry value="1" name="COOPNAV_PLANNER_FLAGS_TARGET_VALID">
        <description>target_x/y/z hold a target.</description>
      </entry>
      <entry value="2" name="COOPNAV_PLANNER_FLAGS_KEEPOUT_ACTIVE">
        <description>The keep-out circle around the UAV constrained the target.</description>
      </entry>
    </enum>
    <enum name="COOPNAV_EPOCH_ACTION">
      <description>What the companion decided for the UGV at one GNSS epoch (lockstep handshake).</description>
      <entry value="0" name="COOPNAV_EPOCH_ACTION_HOLD">
        <description>No new target this epoch: hold.</description>
      </entry>
      <entry value="1" name="COOPNAV_EPOCH_ACTION_GOTO">
        <description>A new guided target was sent before this acknowledgement.</description>
      </entry>
    </enum>
    <enum name="COOPNAV_SIM_CLOCK">
      <description>How coopnav-sim advances time.</description>
      <entry value="0" name="COOPNAV_SIM_CLOCK_REALTIME">
        <description>Paced by the wall clock (times a speed factor).</description>
      </entry>
      <entry value="1" name="COOPNAV_SIM_CLOCK_LOCKSTEP">
        <description>Advances past a GNSS epoch only after the companion answered it.</description>
      </entry>
    </enum>
    <enum name="COOPNAV_SIM_STATE">
      <description>State of coopnav-sim's clock.</description>
      <entry value="0" name="COOPNAV_SIM_STATE_RUNNING">
        <description>Running.</description>
      </entry>
      <entry value="1" name="COOPNAV_SIM_STATE_WAITING">
        <description>All data of epoch epoch_seq have been sent; waiting for the companion's answer.</description>
      </entry>
      <entry value="2" name="COOPNAV_SIM_STATE_FINISHED">
        <description>The scenario has ended; no more data will follow.</description>
      </entry>
    </enum>
    <enum name="COOPNAV_FIX_STATE">
      <description>The relative solution between the vehicles at one epoch (the companion's differential positioning).</description>
      <entry value="0" name="COOPNAV_FIX_STATE_SINGLE">
        <description>No double differences this epoch: the UAV's receiver alone.</description>
      </entry>
      <entry value="1" name="COOPNAV_FIX_STATE_FLOAT">
        <description>Double differences with the UGV's receiver, ambiguities real-valued.</description>
      </entry>
      <entry value="2" name="COOPNAV_FIX_STATE_FIXED">
        <description>Double differences with their integer ambiguities accepted.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="44400" name="COOPNAV_GNSS_EPOCH">
      <description>Header of one receiver's raw GNSS epoch. Exactly count COOPNAV_GNSS_OBS messages with the same receiver and seq follow; the epoch is complete when all have arrived.</description>
      <field type="double" name="t_gps" units="s">True GPS time of reception, continuous seconds since 1980-01-06 (the receiver clock error is in the observables).</field>
      <field type="uint32_t" name="seq">Epoch sequence number (increments by one per epoch).</field>
      <field type="uint8_t" name="receiver" enum="COOPNAV_RECEIVER">Receiver.</field>
      <field type="uint8_t" name="count">Number of COOPNAV_GNSS_OBS that follow for this epoch.</field>
    </message>
    <message id="44401" name="COOPNAV_GNSS_OBS">
      <description>One raw GNSS observation: one satellite at one epoch, with the broadcast satellite state at the signal's transmit time (ECEF frame of the transmit instant; the user applies the Sagnac rotation).</description>
      <field type="double" name="t_gps" units="s">Receiver time of the epoch, GPS seconds since 1980-01-06 (as COOPNAV_GNSS_EPOCH).</field>
      <field type="double" name="pseudorange" units="m">Pseudorange.</field>
      <field type="double" name="carrier_phase">Carrier phase (cycles).</field>
      <field type="double" name="sat_x" units="m">Broadcast satellite position, ECEF X, at transmit time.</field>
      <field type="double" name="sat_y" units="m">Broadcast satellite position, ECEF Y.</field>
      <field type="double" name="sat_z" units="m">Broadcast satellite position, ECEF Z.</field>
      <field type="double" name="sat_clock" units="m">Broadcast satellite clock correction c*dt_sv; the corrected pseudorange is pseudorange + sat_clock.</field>
      <field type="uint32_t" name="seq">Epoch sequence number (as COOPNAV_GNSS_EPOCH).</field>
      <field type="float" name="doppler" units="Hz">Doppler, positive when approaching.</field>
      <field type="float" name="cn0" units="dB-Hz">Carrier-to-noise density.</field>
      <field type="float" name="wavelength" units="m">Carrier wavelength (GLONASS FDMA differs per channel).</field>
      <field type="float" name="sat_vx" units="m/s">Broadcast satellite velocity, ECEF X.</field>
      <field type="float" name="sat_vy" units="m/s">Broadcast satellite velocity, ECEF Y.</field>
      <field type="float" name="sat_vz" units="m/s">Broadcast satellite velocity, ECEF Z.</field>
      <field type="uint8_t" name="receiver" enum="COOPNAV_RECEIVER">Receiver.</field>
      <field type="uint8_t" name="index">Index of this observation in its epoch, 0..count-1.</field>
      <field type="uint8_t" name="count">Number of observations in this epoch.</field>
      <field type="uint8_t" name="gnss_id" enum="COOPNAV_GNSS_SYSTEM">Constellation.</field>
      <field type="uint8_t" name="sv_id">Satellite number within its constellation (PRN or slot), 1..99.</field>
      <field type="uint8_t" name="flags" enum="COOPNAV_OBS_FLAGS">Lock and slip flags.</field>
      <extensions/>
      <field type="double" name="pseudorange_f2" units="m" invalid="NaN">Second-band pseudorange (GPS L2, GLONASS L2, Galileo E5b, BeiDou B2I); NaN when that band has no code. Meaningful only when wavelength_f2 is positive.</field>
      <field type="double" name="carrier_phase_f2" invalid="NaN">Second-band carrier phase (cycles); NaN when not tracked.</field>
      <field type="float" name="doppler_f2" units="Hz" invalid="NaN">Second-band Doppler, positive when approaching; NaN when not tracked.</field>
      <field type="float" name="cn0_f2" units="dB-Hz" invalid="NaN">Second-band carrier-to-noise density; NaN when not tracked.</field>
      <field type="float" name="wavelength_f2" units="m">Second-band carrier wavelength; 0 for a single-frequency observation (every _f2 field is then zero and ignored).</field>
      <field type="uint8_t" name="flags_f2" enum="COOPNAV_OBS_FLAGS">Second-band lock and slip flags.</field>
    </message>
    <message id="44402" name="COOPNAV_NAV_SOLUTION">
      <description>The companion's navigation solution for the UAV and its health, one per GNSS epoch. In lockstep, epoch_seq answers the simulator's epoch (see docs/lockstep.md).</description>
      <field type="double" name="t_gps" units="s">Time of validity, GPS seconds since 1980-01-06.</field>
      <field type="double" name="x" units="m">Position, ECEF X.</field>
      <field type="double" name="y" units="m">Position, ECEF Y.</field>
      <field type="double" name="z" units="m">Position, ECEF Z.</field>
      <field type="uint32_t" name="epoch_seq">GNSS epoch this solution is for (the UAV receiver's seq).</field>
      <field type="float" name="vx" units="m/s">Velocity, ECEF X.</field>
      <field type="float" name="vy" units="m/s">Velocity, ECEF Y.</field>
      <field type="float" name="vz" units="m/s">Velocity, ECEF Z.</field>
      <field type="float[6]" name="covariance" units="m^2">Position covariance in the local ENU frame at the solution, upper triangle: EE, EN, EU, NN, NU, UU.</field>
      <field type="float" name="clock_bias" units="m">Receiver clock bias c*dt_rx.</field>
      <field type="float" name="pdop_gnss" invalid="NaN">PDOP of the satellites used (GNSS only).</field>
      <field type="float" name="pdop_aug" invalid="NaN">PDOP with the UWB range row added (NaN without a range).</field>
      <field type="float" name="uwb_residual" units="m" invalid="NaN">UWB range innovation (measured minus predicted); NaN without a range.</field>
      <field type="float" name="uwb_test_ratio" invalid="NaN">UWB innovation test ratio (squared normalised innovation over the gate); NaN without a range.</field>
      <field type="uint8_t" name="sats_used">Satellites fused this epoch.</field>
      <field type="uint8_t" name="sats_gated">Satellites rejected by the innovation gate this epoch.</field>
      <field type="uint8_t" name="health" enum="COOPNAV_NAV_HEALTH">Health flags.</field>
      <extensions/>
      <field type="uint8_t" name="fix_state" enum="COOPNAV_FIX_STATE">Relative solution to the UGV; SINGLE (0) leaves every following field zero and ignored.</field>
      <field type="uint8_t" name="fixed_count">Double-difference ambiguities fixed.</field>
      <field type="float" name="fix_ratio" invalid="NaN">Ratio test statistic of the integer search; NaN when no search ran.</field>
      <field type="float[3]" name="baseline" units="m">UAV position minus the UGV's, local ENU at the solution: east, north, up.</field>
    </message>
    <message id="44403" name="COOPNAV_PLANNER_STATUS">
      <description>The UGV planner's decision at one GNSS epoch.</description>
      <field type="double" name="t_gps" units="s">GPS seconds since 1980-01-06.</field>
      <field type="double" name="target_x" units="m">Target UGV position, ECEF X (valid if flags has TARGET_VALID).</field>
      <field type="double" name="target_y" units="m">Target UGV position, ECEF Y.</field>
      <field type="double" name="target_z" units="m">Target UGV position, ECEF Z.</field>
      <field type="uint32_t" name="epoch_seq">GNSS epoch of the decision.</field>
      <field type="float" name="keepout_radius" units="m">Keep-out radius around the UAV.</field>
      <field type="float" name="predicted_pdop" invalid="NaN">Augmented PDOP predicted at the target.</field>
      <field type="uint8_t" name="strategy" enum="COOPNAV_PLANNER_STRATEGY">Strategy.</field>
      <field type="uint8_t" name="flags" enum="COOPNAV_PLANNER_FLAGS">Flags.</field>
    </message>
    <message id="44404" name="COOPNAV_TRUTH">
      <description>SIMULATION TRUTH - sent by coopnav-sim only, for scoring and plots. Never fuse it into a navigation filter; a real vehicle never sends it.</description>
      <field type="double" name="t_gps" units="s">GPS seconds since 1980-01-06.</field>
      <field type="double" name="x" units="m">True position, ECEF X.</field>
      <field type="double" name="y" units="m">True position, ECEF Y.</field>
      <field type="double" name="z" units="m">True position, ECEF Z.</field>
      <field type="double" name="clock_bias" units="m">True receiver clock bias c*dt_rx.</field>
      <field type="float" name="vx" units="m/s">True velocity, ECEF X.</field>
      <field type="float" name="vy" units="m/s">True velocity, ECEF Y.</field>
      <field type="float" name="vz" units="m/s">True velocity, ECEF Z.</field>
      <field type="float[4]" name="q">True attitude quaternion body (FRD) to ECEF, w x y z.</field>
      <field type="float" name="clock_drift" units="m/s">True receiver clock drift c*d(dt_rx)/dt.</field>
      <field type="uint8_t" name="vehicle" enum="COOPNAV_RECEIVER">Vehicle.</field>
    </message>
    <message id="44405" name="COOPNAV_EPOCH_ACK">
      <description>Lockstep handshake, companion to UGV: the companion has sent everything it will send the UGV for GNSS epoch epoch_seq (a guided target before this message, or nothing: hold).</description>
      <field type="double" name="t_gps" units="s">Time of the epoch answered, GPS seconds since 1980-01-06.</field>
      <field type="uint32_t" name="epoch_seq">GNSS epoch answered (the UAV receiver's seq).</field>
      <field type="uint8_t" name="target_system">System ID of the UGV.</field>
      <field type="uint8_t" name="target_component">Component ID of the UGV.</field>
      <field type="uint8_t" name="action" enum="COOPNAV_EPOCH_ACTION">GOTO if a target was sent for this epoch, HOLD otherwise.</field>
    </message>
    <message id="44406" name="COOPNAV_SIM_STATUS">
      <description>coopnav-sim's clock state, sent on both links after the last message of each GNSS epoch and once more when the scenario ends.</description>
      <field type="double" name="t_gps" units="s">Simulation time, GPS seconds since 1980-01-06.</field>
      <field type="uint32_t" name="epoch_seq">Last GNSS epoch sent.</field>
      <field type="float" name="timeout" units="s">Lockstep: how long the simulator waits for the answer before it exits.</field>
      <field type="uint8_t" name="clock" enum="COOPNAV_SIM_CLOCK">Clock mode.</field>
      <field type="uint8_t" name="state" enum="COOPNAV_SIM_STATE">State.</field>
    </message>
    <message id="44407" name="COOPNAV_UWB_SIGNAL">
      <description>What a UWB radio reports of the signal of one range (a DW1000/DW3000-style receiver's diagnostics), sent just before the RANGING_BEACON of the same range (same time_usec, beacon_id and sequence). A blocked direct path lowers the first path's power against the total: RANGING_BEACON's SIGNAL_POOR is set when rx_power - fp_power exceeds 6 dB.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp of the range (UNIX epoch), as in its RANGING_BEACON.</field>
      <field type="uint16_t" name="beacon_id" instance="true">ID of the ranging beacon, as in its RANGING_BEACON.</field>
      <field type="uint8_t" name="sequence">Sequence number of its RANGING_BEACON.</field>
      <field type="float" name="rx_power" units="dBm" invalid="NaN">Estimated total received power.</field>
      <field type="float" name="fp_power" units="dBm" invalid="NaN">Estimated first-path power.</field>
    </message>
  </messages>
</mavlink>
