<?xml version="1.0"?>
<!--
  cpf-guidance MAVLink dialect: cooperative path following (CPF) coordination messages.

  It includes ardupilotmega.xml (which includes common.xml), so one generated codec speaks
  both ArduPlane's telemetry (WIND, id 168, is only in ardupilotmega.xml) and the
  coordination messages below. Message ids 24000-24099 are outside every allocated range
  (see docs/FACTS.md) and below 65536, so MESSAGE_INTERVAL can name them.

  Conventions shared by the CPF_* messages:
  - The sender is the MAVLink header's system id (the aircraft id of the mission).
  - time_usec of CPF_EVENT/QUERY/REPLY is the SENDER's guidance clock: its autopilot's time
    since boot (clock autopilot, the default: comparable between aircraft
    only when they share one clock, as in the SITL), or UNIX time from its autopilot's GPS
    time counted from 2020-01-01T00:00:00Z (clock unix: one time base for a real team;
    cpf_guidance/companion/clock.py). A team must use one of the two, all alike.
  - theta, v_r and q are double so that values cross the link bit-exactly: a SITL run
    reproduces an in-process run bit-identically.
  - target_system 0 means broadcast (every neighbour); target_component 0 means any.
  - CPF_LOCKSTEP_ACK (24010) belongs to the lockstep SITL only (cpf_guidance/wire/lockstep.py):
    a companion's "done with frame k" signal to its autopilot stand-in. CPF_LOCKSTEP_TICK
    (24011) too: the stand-in's "frame k has begun" to a companion whose autopilot link the
    fault timeline has cut (no telemetry reaches it, so it would have no clock).
  - CPF_COORD_SEQ (24012) and CPF_COORD_RESEND (24013) number the coordination messages of
    each link (sender to receiver) and ask for lost ones again; CPF_LOCKSTEP_SENT (24014)
    carries a link's count through the lockstep barrier, so that a receiver knows what it
    must hold before it steps (cpf_guidance/wire/lockstep.py, "Recovery").
  - Leaving and rejoining coordination are CPF_EVENT flags (CPF_EVENT_FLAGS LEAVING and
    REJOIN), not a message of their own: a leaving aircraft's last θ, v_r and sequence
    number travel with the announcement, so neighbours drop it with a consistent state.

  Generated into cpf_guidance/wire/cpfmav.py by tools/gen_dialect.py; edit this file, then
  regenerate (a test fails when the committed codec is out of date).
-->
<mavlink>
  <include>ardupilotmega.xml</include>
  <enums>
    <enum name="CPF_EVENT_FLAGS" bitmask="true">
      <description>Why a CPF_EVENT was sent (the flags field). Same bits as cpf_guidance.core.types.MessageKind.</description>
      <entry value="1" name="CPF_EVENT_FLAGS_EVENT">
        <description>The trigger rule fired (or a periodic update).</description>
      </entry>
      <entry value="2" name="CPF_EVENT_FLAGS_REFRESH">
        <description>The refresh interval T_max elapsed without an event.</description>
      </entry>
      <entry value="4" name="CPF_EVENT_FLAGS_INITIAL">
        <description>First announcement of the sender's state when it engages.</description>
      </entry>
      <entry value="8" name="CPF_EVENT_FLAGS_LEAVING">
        <description>The sender leaves coordination (out of GUIDED, autopilot link lost); neighbours stop coordinating with it.</description>
      </entry>
      <entry value="16" name="CPF_EVENT_FLAGS_REJOIN">
        <description>The sender is back after LEAVING; neighbours re-admit it.</description>
      </entry>
    </enum>
    <enum name="CPF_LOCKSTEP_FLAGS" bitmask="true">
      <description>Kind of a CPF_LOCKSTEP_ACK (the flags field).</description>
      <entry value="1" name="CPF_LOCKSTEP_FLAGS_START">
        <description>The companion has sent its start-up requests (stream intervals) and waits for the first frame; time_usec is 0.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="24000" name="CPF_EVENT">
      <description>A coordination update broadcast at the sender's event: its coordination state theta = gamma - s, the correction v_r it holds from now on, and q at the event. A neighbour reconstructs theta_j(t) = theta + (v_d + v_r)(t - time_usec) from it.</description>
      <field type="uint64_t" name="time_usec" units="us">Sender's guidance time of the event (its autopilot's time since boot, or UNIX time since 2020-01-01 with the unix clock).</field>
      <field type="double" name="theta" units="m">Coordination state theta = gamma - s at the event, metres of the reference path.</field>
      <field type="double" name="v_r" units="m/s">Coordination correction held from the event on, m/s of gamma.</field>
      <field type="double" name="q" units="m">Disagreement q_i = sum over neighbours of (theta_i - theta_j) at the event.</field>
      <field type="uint32_t" name="seq">Sender's event sequence number, increasing by one per update.</field>
      <field type="uint8_t" name="flags" enum="CPF_EVENT_FLAGS" display="bitmask">Kind of update.</field>
      <field type="uint8_t" name="target_system">Neighbour addressed, 0 for broadcast.</field>
      <field type="uint8_t" name="target_component">Component addressed, 0 for any.</field>
    </message>
    <message id="24001" name="CPF_QUERY">
      <description>The paper's query protocol: at its event the sender asks a neighbour for its current theta; answered with CPF_REPLY.</description>
      <field type="uint64_t" name="time_usec" units="us">Sender's guidance time of the query.</field>
      <field type="uint32_t" name="seq">Sender's query sequence number.</field>
      <field type="uint8_t" name="target_system">Neighbour asked.</field>
      <field type="uint8_t" name="target_component">Component addressed, 0 for any.</field>
    </message>
    <message id="24002" name="CPF_REPLY">
      <description>Answer to a CPF_QUERY: the replier's theta and held correction at time_usec.</description>
      <field type="uint64_t" name="time_usec" units="us">Replier's guidance time at which theta holds.</field>
      <field type="double" name="theta" units="m">Replier's coordination state at time_usec.</field>
      <field type="double" name="v_r" units="m/s">Replier's held coordination correction.</field>
      <field type="uint32_t" name="query_seq">seq of the CPF_QUERY answered.</field>
      <field type="uint32_t" name="seq">Replier's reply sequence number.</field>
      <field type="uint8_t" name="target_system">System that asked.</field>
      <field type="uint8_t" name="target_component">Component addressed, 0 for any.</field>
    </message>
    <message id="24010" name="CPF_LOCKSTEP_ACK">
      <description>Lockstep SITL only (never sent to a real autopilot): the companion is done with the frame at time_usec. It sends, for each frame, first its coordination datagrams to its neighbours, then its commands to the autopilot, then this message; the stand-in applies the commands and advances only when every companion has acknowledged the frame.</description>
      <field type="uint64_t" name="time_usec" units="us">Autopilot time of the frame done (GLOBAL_POSITION_INT.time_boot_ms x 1000 of that frame); 0 with flags START.</field>
      <field type="uint32_t" name="coord_sent">Coordination datagrams the sender sent to its neighbours for this frame (diagnostics).</field>
      <field type="uint8_t" name="target_system">Autopilot (stand-in) system id.</field>
      <field type="uint8_t" name="target_component">Autopilot component id.</field>
      <field type="uint8_t" name="flags" enum="CPF_LOCKSTEP_FLAGS" display="bitmask">Kind of acknowledgement.</field>
    </message>
    <message id="24011" name="CPF_LOCKSTEP_TICK">
      <description>Lockstep SITL only, a test artefact (never sent by or to a real autopilot): sent by an autopilot stand-in, in place of the frame's telemetry, to a companion whose autopilot link is cut by the mission's fault timeline. It carries no telemetry, only the frame's time, so that the companion can tell how long its autopilot has been silent in simulated time (it declares it lost after its timeout, as a real companion does by its own clock) and acknowledge the frame with CPF_LOCKSTEP_ACK.</description>
      <field type="uint64_t" name="time_usec" units="us">The stand-in's autopilot time (its time_boot_ms x 1000) of the frame that has begun.</field>
      <field type="uint8_t" name="target_system">Companion system id.</field>
      <field type="uint8_t" name="target_component">Companion component id.</field>
    </message>
    <message id="24012" name="CPF_COORD_SEQ">
      <description>Ahead of a coordination message (CPF_EVENT, CPF_QUERY or CPF_REPLY) in the same datagram: its number on the link from the sender (the header's system id) to target_system, counting from 1. A receiver recognises a lost message by the gap, a duplicate by a number it holds, and hands them over in the sender's order.</description>
      <field type="uint32_t" name="seq">Number of the coordination message that follows on this link (1, 2, ...).</field>
      <field type="uint8_t" name="target_system">Receiver of the coordination message.</field>
      <field type="uint8_t" name="target_component">Component addressed, 0 for any.</field>
    </message>
    <message id="24013" name="CPF_COORD_RESEND">
      <description>Sent by a receiver to a sender's coordination address: send me again your coordination messages first_seq..last_seq of this link (CPF_COORD_SEQ numbers), each in its own datagram, in order.</description>
      <field type="uint32_t" name="first_seq">First CPF_COORD_SEQ number wanted.</field>
      <field type="uint32_t" name="last_seq">Last CPF_COORD_SEQ number wanted.</field>
      <field type="uint8_t" name="target_system">Sender of the messages wanted.</field>
      <field type="uint8_t" name="target_component">Component addressed, 0 for any.</field>
    </message>
    <message id="24014" name="CPF_LOCKSTEP_SENT">
      <description>Lockstep SITL only: how many coordination messages the aircraft sender has sent to the aircraft receiver so far. A companion puts one per neighbour whose count changed in its frame's CPF_LOCKSTEP_ACK datagram; the stand-in passes the receiver's on in its next frame datagram, and the receiver acknowledges that frame only once it holds messages 1..count of the link.</description>
      <field type="uint32_t" name="count">Coordination messages sent on the link so far (the last CPF_COORD_SEQ number).</field>
      <field type="uint8_t" name="sender">Aircraft (system id) that sent them.</field>
      <field type="uint8_t" name="receiver">Aircraft (system id) they were sent to.</field>
      <field type="uint8_t" name="target_system">System addressed (the stand-in, or the receiver's companion).</field>
      <field type="uint8_t" name="target_component">Component addressed, 0 for any.</field>
    </message>
  </messages>
</mavlink>
