<?xml version="1.0"?>
<!--
  flock-mav MAVLink dialect: MAVLink common messages plus what our stack adds.
  Message ids 52100-52199 (unallocated in the MAVLink registry):
    52100-52109 perception (simulator -> onboard agent, companion link)
    52110-52119 ground truth (simulator's world tlog)
    52120-52139 onboard agent (agent -> companion link and logs)
  Positions are metres in the named vehicle's LOCAL_NED frame (x north, y east, z down, origin at
  that vehicle's GPS_GLOBAL_ORIGIN = its home), like LOCAL_POSITION_NED.
  Regenerate the Python module with `python -m flock_mav.protocol.generate` after any change.
-->
<mavlink>
  <include>common.xml</include>
  <dialect>52</dialect>
  <enums>
    <enum name="FLOCK_EVENT_KIND">
      <description>What a FLOCK_EVENT records.</description>
      <entry value="1" name="FLOCK_EVENT_COLLISION">
        <description>Two vehicles (other = a vehicle index) or a vehicle and an obstacle (obstacle = its index) came into contact; impulse is the contact impulse of the first step.</description>
      </entry>
      <entry value="2" name="FLOCK_EVENT_CRASH">
        <description>The vehicle crashed: link-silent on both links, input ignored, body frozen in place.</description>
      </entry>
      <entry value="3" name="FLOCK_EVENT_ACTIVATION">
        <description>A complete snapshot (snapshot_id) was delivered to the vehicle's companion link: one Look. value = number of robot points in it. With telemetry perception: a FLOCK_LOOK (snapshot_id = its look_id) was sent, value = 0.</description>
      </entry>
      <entry value="4" name="FLOCK_EVENT_STRAGGLER">
        <description>No setpoint answered activation snapshot_id within the answer timeout; value = seconds waited (wall seconds in lockstep, sim seconds otherwise).</description>
      </entry>
      <entry value="5" name="FLOCK_EVENT_ANSWER">
        <description>The setpoint answering activation snapshot_id arrived; x, y, z = its position target (LOCAL_NED).</description>
      </entry>
      <entry value="6" name="FLOCK_EVENT_MOVE_DONE">
        <description>The move answering activation snapshot_id ended: value = 1 reached the setpoint, 0 timed out.</description>
      </entry>
      <entry value="7" name="FLOCK_EVENT_FAULT">
        <description>A link fault was set or cleared on the vehicle (see the simulator's control interface); value = drop probability, impulse = latency in seconds, other = 0 ground link, 1 companion link, 2 snapshots gate (value 1 stopped, 0 resumed).</description>
      </entry>
      <entry value="8" name="FLOCK_EVENT_AGENT_FAULT">
        <description>A fault was relayed to the vehicle's onboard agent (FLOCK_AGENT_FAULT); value = fault kind.</description>
      </entry>
    </enum>
    <enum name="FLOCK_AGENT_FAULT_KIND">
      <description>Faults the simulator or a mission runner can inject into an onboard agent.</description>
      <entry value="1" name="FLOCK_AGENT_FAULT_MEMORY_CORRUPTION">
        <description>Corrupt the agent's memory (variant = which corruption case, seed = its random seed) while it waits, during [start_ms, end_ms] of sim time.</description>
      </entry>
    </enum>
    <enum name="FLOCK_AGENT_BELIEF_FLAGS" bitmask="true">
      <description>Flags of FLOCK_AGENT_BELIEF.</description>
      <entry value="1" name="FLOCK_AGENT_BELIEF_IS_LEADER">
        <description>The agent believes it is the leader.</description>
      </entry>
      <entry value="2" name="FLOCK_AGENT_BELIEF_HAS_RANK">
        <description>rank and robot_count are valid.</description>
      </entry>
      <entry value="4" name="FLOCK_AGENT_BELIEF_HAS_LEADER">
        <description>leader_x, leader_y are valid.</description>
      </entry>
      <entry value="8" name="FLOCK_AGENT_BELIEF_HAS_TARGET">
        <description>target_x, target_y are valid.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="52100" name="FLOCK_SNAPSHOT">
      <description>One part of a neighbour snapshot, sent on a vehicle's companion link: the positions of the other vehicles (crashed ones included) and the nearest point of each obstacle in range, all from one instant, in the receiving vehicle's LOCAL_NED. Entry e of the whole snapshot is in part e // 18 at slot e % 18; entries [0, robot_count) are robots, the next obstacle_count are obstacle points. Robots are in an order that depends on positions only; no identity is sent. A snapshot is complete when all part_count parts with the same snapshot_id have arrived.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sim time of the instant the positions are from.</field>
      <field type="uint32_t" name="snapshot_id">Increasing per vehicle, from 1.</field>
      <field type="float" name="own_x" units="m">The receiving vehicle's own position, north.</field>
      <field type="float" name="own_y" units="m">Own position, east.</field>
      <field type="float" name="own_z" units="m">Own position, down.</field>
      <field type="uint16_t" name="robot_count">Robot entries in the whole snapshot (the receiving vehicle excluded).</field>
      <field type="uint16_t" name="obstacle_count">Obstacle-point entries in the whole snapshot.</field>
      <field type="uint8_t" name="part_index">This part's index, from 0.</field>
      <field type="uint8_t" name="part_count">Number of parts of this snapshot (at least 1).</field>
      <field type="uint8_t" name="count">Valid entries in this part (0 to 18).</field>
      <field type="float[18]" name="x" units="m">Entries' north.</field>
      <field type="float[18]" name="y" units="m">Entries' east.</field>
      <field type="float[18]" name="z" units="m">Entries' down.</field>
    </message>
    <message id="52101" name="FLOCK_LOOK">
      <description>Look now: the simulator's scheduler activates the onboard agent of a vehicle whose perception is the swarm's own telemetry. It carries no position; the agent builds its snapshot from the fixes it has heard. The setpoint that answers it carries its time_boot_ms, as for FLOCK_SNAPSHOT; a resent copy has the same look_id.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sim time of the activation.</field>
      <field type="uint32_t" name="look_id">Increasing per vehicle, from 1 (the activation's snapshot_id in FLOCK_EVENT).</field>
    </message>
    <message id="52110" name="FLOCK_EVENT">
      <description>A ground-truth event in the simulator's world tlog, sent from the vehicle's system id.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sim time of the event.</field>
      <field type="uint32_t" name="snapshot_id">The activation it concerns (0 if none).</field>
      <field type="float" name="x" units="m">The vehicle's position at the event, north (its LOCAL_NED).</field>
      <field type="float" name="y" units="m">Position, east.</field>
      <field type="float" name="z" units="m">Position, down.</field>
      <field type="float" name="impulse" units="N.s">Contact impulse (COLLISION) or latency in seconds (FAULT).</field>
      <field type="float" name="value">Event-specific value (see FLOCK_EVENT_KIND).</field>
      <field type="uint16_t" name="vehicle">The vehicle's index (0-based; its sysid is index + 1 below 254).</field>
      <field type="uint16_t" name="other">The other vehicle's index for COLLISION, or 65535.</field>
      <field type="uint16_t" name="obstacle">The obstacle's index for COLLISION, or 65535.</field>
      <field type="uint8_t" name="kind" enum="FLOCK_EVENT_KIND">What happened.</field>
    </message>
    <message id="52120" name="FLOCK_AGENT_BELIEF">
      <description>What an onboard agent believed after one activation, in its own LOCAL_NED (it knows no identities). NaN marks an unknown position.</description>
      <field type="uint64_t" name="memory_digest">A digest of the agent's memory after the step (0 for an oblivious algorithm).</field>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sim time of the snapshot the step used.</field>
      <field type="uint32_t" name="snapshot_id">The snapshot the step used.</field>
      <field type="uint32_t" name="activation_count">Activations completed by this agent, this one included.</field>
      <field type="float" name="leader_x" units="m">Believed leader, north.</field>
      <field type="float" name="leader_y" units="m">Believed leader, east.</field>
      <field type="float" name="target_x" units="m">Formation target, north.</field>
      <field type="float" name="target_y" units="m">Formation target, east.</field>
      <field type="float" name="destination_x" units="m">Destination sent this activation, north.</field>
      <field type="float" name="destination_y" units="m">Destination sent this activation, east.</field>
      <field type="uint16_t" name="rank">The agent's own rank (0 = leader).</field>
      <field type="uint16_t" name="robot_count">Robots in the believed rank sequence.</field>
      <field type="uint16_t" name="suspected_count">Robots suspected crashed (listed in FLOCK_AGENT_SUSPECTED).</field>
      <field type="uint8_t" name="flags" enum="FLOCK_AGENT_BELIEF_FLAGS">Which fields are valid.</field>
    </message>
    <message id="52121" name="FLOCK_AGENT_SUSPECTED">
      <description>One part of the set of positions an agent suspects to be crashed robots, after the activation of FLOCK_AGENT_BELIEF with the same snapshot_id; entry e is in part e // 20.</description>
      <field type="uint32_t" name="snapshot_id">The snapshot the step used.</field>
      <field type="float[20]" name="x" units="m">Suspected positions, north.</field>
      <field type="float[20]" name="y" units="m">Suspected positions, east.</field>
      <field type="uint8_t" name="part_index">This part's index, from 0.</field>
      <field type="uint8_t" name="part_count">Number of parts.</field>
      <field type="uint8_t" name="count">Valid entries in this part.</field>
    </message>
    <message id="52130" name="FLOCK_AGENT_FAULT">
      <description>A fault to inject into the onboard agent on this companion link (relayed by the simulator's control interface, or sent by a mission runner).</description>
      <field type="uint32_t" name="start_ms" units="ms">Sim time the fault starts.</field>
      <field type="uint32_t" name="end_ms" units="ms">Sim time the fault ends.</field>
      <field type="uint32_t" name="seed">Seed of the fault's randomness.</field>
      <field type="float" name="value">Fault-specific magnitude.</field>
      <field type="uint8_t" name="target_system">System id of the agent's vehicle.</field>
      <field type="uint8_t" name="target_component">Component id of the agent (0 = any).</field>
      <field type="uint8_t" name="kind" enum="FLOCK_AGENT_FAULT_KIND">Fault kind.</field>
      <field type="uint8_t" name="variant">Which variant of the fault (for memory corruption: the corruption case).</field>
    </message>
  </messages>
</mavlink>
