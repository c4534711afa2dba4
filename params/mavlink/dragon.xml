<?xml version="1.0"?>
<!-- DRAGON private dialect: what common.xml lacks for the articulated vectored-thrust robot.
     Frames: positions and vectors in standard-style fields are NED/FRD like common.xml; joint, gimbal and
     thrust values are frame-free (radians, newtons) in the robot's own joint order
     [q1_pitch, q1_yaw, q2_pitch, q2_yaw, ...], rotors in link order. Message ids 50000+.
     Regenerate the committed Python module with `python -m tools.gen_dialect`. -->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="DRAGON_ALLOC_BRANCH" bitmask="true">
      <description>Which allocation branches ran this tick (bitmask).</description>
      <entry value="1" name="DRAGON_ALLOC_BRANCH_TWO_STAGE"><description>Two-stage allocation (proposed method).</description></entry>
      <entry value="2" name="DRAGON_ALLOC_BRANCH_CONVENTIONAL"><description>Conventional full allocation (Zhao et al. 2021).</description></entry>
      <entry value="4" name="DRAGON_ALLOC_BRANCH_SR_INVERSE"><description>Large thrust force avoidance (Alg. 1).</description></entry>
      <entry value="8" name="DRAGON_ALLOC_BRANCH_SINGULARITY"><description>Singularity avoidance roll offset active (eq 86).</description></entry>
      <entry value="16" name="DRAGON_ALLOC_BRANCH_SATURATED"><description>An actuator limit was hit; residual reported.</description></entry>
      <entry value="32" name="DRAGON_ALLOC_BRANCH_NOT_CONVERGED"><description>Stage-1 iteration hit its cap.</description></entry>
    </enum>
    <enum name="DRAGON_SERVO_TORQUE_OFF" bitmask="true">
      <description>Which servos have their torque off (MAV_CMD_DRAGON_SERVO_TORQUE; bitmask, 0: all on).</description>
      <entry value="1" name="DRAGON_SERVO_TORQUE_OFF_JOINTS"><description>The joint servos are limp.</description></entry>
      <entry value="2" name="DRAGON_SERVO_TORQUE_OFF_GIMBALS"><description>The gimbal servos are limp.</description></entry>
    </enum>
    <enum name="DRAGON_SIM_EVENT">
      <description>Scripted scene events and fault injections sent to the SITL bridge.</description>
      <entry value="1" name="DRAGON_SIM_EVENT_RELEASE_OBJECT"><description>The scripted hand releases the held object.</description></entry>
      <entry value="2" name="DRAGON_SIM_EVENT_PUSH_PLATE"><description>Start of a plate push phase (marker for logs).</description></entry>
      <entry value="3" name="DRAGON_SIM_EVENT_MOCAP_DROPOUT"><description>param2: duration s.</description></entry>
      <entry value="4" name="DRAGON_SIM_EVENT_MOCAP_LATENCY"><description>param2: extra latency s.</description></entry>
      <entry value="5" name="DRAGON_SIM_EVENT_ROTOR_LOSS"><description>param2: rotor index, param3: remaining thrust fraction.</description></entry>
      <entry value="6" name="DRAGON_SIM_EVENT_SERVO_STUCK"><description>param2: servo index.</description></entry>
      <entry value="7" name="DRAGON_SIM_EVENT_NOISE_SCALE"><description>param2: sensor noise scale factor.</description></entry>
      <entry value="8" name="DRAGON_SIM_EVENT_GRAB_OBJECT"><description>The scripted hand holds the object again.</description></entry>
      <entry value="9" name="DRAGON_SIM_EVENT_BATTERY_SOC"><description>param2: the pack's state of charge drops to this (0..1).</description></entry>
      <entry value="10" name="DRAGON_SIM_EVENT_IMU_DROPOUT"><description>param2: no IMU samples for this long, s.</description></entry>
    </enum>
    <enum name="MAV_MODE_PROPERTY" bitmask="true">
      <description>Mode properties (as development.xml defines them; the pinned pymavlink's common.xml lacks them).</description>
      <entry value="1" name="MAV_MODE_PROPERTY_ADVANCED"><description>If set, this mode is an advanced mode.</description></entry>
      <entry value="2" name="MAV_MODE_PROPERTY_NOT_USER_SELECTABLE"><description>If set, this mode should not be added to the list of selectable modes.</description></entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="50100" name="MAV_CMD_DRAGON_TRANSFORM" hasLocation="false" isDestination="false">
        <description>Transform to a named pose; the name comes in DRAGON_TRANSFORM_REQUEST, which is ACKed with this command id. As COMMAND_LONG: param1 = pose index in the vehicle's sorted pose list. Also a mission item (MAV_FRAME_MISSION, no position): executed in order, the mission continues when the pose is reached. The DRAGON commands 50100-50109 are mission items as well as commands; 50110+ are SITL only.</description>
        <param index="1" label="Pose index">Index in the sorted list of named poses.</param>
        <param index="2" label="Duration" units="s">Minimum duration, 0 = as fast as the joint speed limit allows.</param>
      </entry>
      <entry value="50101" name="MAV_CMD_DRAGON_GRASP" hasLocation="false" isDestination="false">
        <description>Grasp the object between the two end effectors with vectored thrust.</description>
        <param index="1" label="Contact force" units="N">Desired contact normal force, 0 = parameter default.</param>
      </entry>
      <entry value="50102" name="MAV_CMD_DRAGON_RELEASE" hasLocation="false" isDestination="false">
        <description>Release the grasped object.</description>
      </entry>
      <entry value="50103" name="MAV_CMD_DRAGON_MANIPULATE" hasLocation="false" isDestination="false">
        <description>Start (param1=1) end-effector manipulation of the scene object towards a goal pose, or stop it (param1=0).</description>
        <param index="1" label="Start">1 start, 0 stop (abort: hover in place).</param>
        <param index="2" label="Goal north" units="m">Object goal position, local NED x (start only).</param>
        <param index="3" label="Goal east" units="m">Object goal position, local NED y (start only).</param>
        <param index="4" label="Goal yaw" units="rad">Object goal yaw, NED heading (start only; NaN: its present yaw).</param>
        <param index="5" label="Contact">0 side of the plate (push), 1 bottom (drag with f_eta = MANIP_F_ETA).</param>
      </entry>
      <entry value="50104" name="MAV_CMD_DRAGON_SERVO_TORQUE" hasLocation="false" isDestination="false">
        <description>Servo torque off or on, only while disarmed (not a mission item). With the joints' torque off they are limp and can be placed by hand: a robot powered up in a pose it cannot fly from (a straight chain lying on the floor) is set into one it can. Turned on again, the joints hold where they are (the named pose within ARM_JOINT_TOL, else the measured angles). Arming, forced or not, is refused while any servo's torque is off.</description>
        <param index="1" label="Enable">1 torque on, 0 torque off.</param>
        <param index="2" label="Servos">0 all, 1 the joints, 2 the gimbals.</param>
      </entry>
      <entry value="50110" name="MAV_CMD_DRAGON_SIM_EVENT" hasLocation="false" isDestination="false">
        <description>SITL bridge only: trigger a scene event or fault (DRAGON_SIM_EVENT in param1).</description>
        <param index="1" label="Event" enum="DRAGON_SIM_EVENT">Event.</param>
        <param index="2" label="Arg 1">Event argument.</param>
        <param index="3" label="Arg 2">Event argument.</param>
        <param index="4" label="Time" units="s">Simulation time at which to apply it (0 or NaN: at the next step); refused (DENIED) when already past. Lets a lockstep client place an event at an exact simulation time.</param>
      </entry>
    </enum>
  </enums>
  <messages>
    <!-- ============================== SITL link: flight stack <-> bridge (lockstep) ============================== -->
    <message id="435" name="AVAILABLE_MODES">
      <description>Standard modes (RFC 0016; defined as in development.xml, which the pinned pymavlink's common.xml lacks). Information about one flight mode; request all with MAV_CMD_REQUEST_MESSAGE (param1 435, param2 0) or one by its index (param2).</description>
      <field type="uint8_t" name="number_modes">The total number of available modes for the current vehicle type.</field>
      <field type="uint8_t" name="mode_index">The current mode index within number_modes, indexed from 1.</field>
      <field type="uint8_t" name="standard_mode" enum="MAV_STANDARD_MODE">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">A bitfield for use for autopilot-specific flags</field>
      <field type="uint32_t" name="properties" enum="MAV_MODE_PROPERTY">Mode properties.</field>
      <field type="char[35]" name="mode_name">Name of custom mode, with null termination character. Should be omitted for standard modes.</field>
    </message>
    <message id="436" name="CURRENT_MODE">
      <description>Standard modes (RFC 0016; as in development.xml). The current mode, emitted on any mode change and at a low rate (nominally 0.5 Hz).</description>
      <field type="uint8_t" name="standard_mode" enum="MAV_STANDARD_MODE">Standard mode.</field>
      <field type="uint32_t" name="custom_mode">A bitfield for use for autopilot-specific flags</field>
      <field type="uint32_t" name="intended_custom_mode" invalid="0">The custom_mode of the mode that was last commanded by the user. 0 indicates the intended custom mode is unknown/not supplied</field>
    </message>
    <message id="437" name="AVAILABLE_MODES_MONITOR">
      <description>Standard modes (RFC 0016; as in development.xml). A change to the sequence number indicates that the set of AVAILABLE_MODES has changed.</description>
      <field type="uint8_t" name="seq">Sequence number. The value iterates sequentially whenever AVAILABLE_MODES changes.</field>
    </message>
    <message id="50000" name="DRAGON_ACTUATOR_COMMAND">
      <description>Actuator outputs for one control period, in hardware units: ESC duty per fan and servo targets in counts. In lockstep the bridge steps physics only after receiving the command for frame_seq.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time of the sensor frame this command answers.</field>
      <field type="uint32_t" name="frame_seq">Sequence number of the sensor frame this command answers.</field>
      <field type="uint8_t" name="n_esc">Number of valid ESC outputs.</field>
      <field type="uint8_t" name="n_servo">Number of valid servo outputs.</field>
      <field type="uint8_t" name="armed">1 when armed (ESCs live).</field>
      <field type="uint32_t" name="servo_torque_enable">Bitmask of servos with torque enabled.</field>
      <field type="float[16]" name="esc_duty">ESC duty cycle per fan, 0..1, fans in link order (two per module).</field>
      <field type="int16_t[24]" name="servo_target">Servo target in counts: joints first (joint order), then gimbals (roll, pitch per link).</field>
    </message>
    <message id="50001" name="DRAGON_SERVO_STATE">
      <description>Servo states as the servo bus reports them (bridge -> flight stack).</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="uint8_t" name="n_servo">Number of valid entries.</field>
      <field type="int16_t[24]" name="position">Angle in counts.</field>
      <field type="float[24]" name="velocity" units="rad/s">Angular velocity.</field>
      <field type="int16_t[24]" name="load">Load in the servo's torque units (torque = load * torque_scale).</field>
      <field type="uint8_t[24]" name="error">Servo error flags (0 = ok; 1 = stuck; 2 = overload).</field>
    </message>
    <message id="50002" name="DRAGON_SIM_FRAME">
      <description>End of one lockstep sensor frame: all sensor messages for time_usec have been sent; the flight stack answers with DRAGON_ACTUATOR_COMMAND for frame_seq.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time of this frame.</field>
      <field type="uint32_t" name="frame_seq">Frame sequence number.</field>
      <field type="uint32_t" name="period_us" units="us">Control period the bridge will step before the next frame.</field>
      <field type="uint8_t" name="lockstep">1 when the bridge waits for the command, 0 when free-running.</field>
    </message>
    <message id="50003" name="DRAGON_OBJECT_POSE">
      <description>Motion-capture pose of a scene object (plate, box, cylinder), NED.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
      <field type="uint8_t" name="object_id">Object index in the scene.</field>
      <field type="char[16]" name="name">Object name.</field>
      <field type="float[3]" name="position" units="m">Position NED.</field>
      <field type="float[4]" name="q">Attitude quaternion w, x, y, z (FRD body to NED).</field>
    </message>
    <message id="50004" name="DRAGON_GROUND_TRUTH">
      <description>Simulator ground truth of the root link and the whole-body CoG, NED (for reports, never for control).</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="float[3]" name="root_position" units="m">Root link origin, NED.</field>
      <field type="float[4]" name="root_q">Root link attitude w, x, y, z (FRD to NED).</field>
      <field type="float[3]" name="cog_position" units="m">Whole-body centre of gravity, NED.</field>
      <field type="float[3]" name="cog_velocity" units="m/s">Whole-body CoG velocity, NED.</field>
      <field type="float[3]" name="root_rates" units="rad/s">Root link angular velocity, FRD.</field>
    </message>
    <!-- ============================== GCS link: vehicle status and DRAGON commands ============================== -->
    <message id="50010" name="DRAGON_CONTROL_STATUS">
      <description>Controller and allocation status of one tick.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
      <field type="uint8_t" name="method">0 proposed two-stage, 1 conventional.</field>
      <field type="uint8_t" name="branch" enum="DRAGON_ALLOC_BRANCH" display="bitmask">Allocation branches that ran.</field>
      <field type="uint8_t" name="n_rotors">Number of valid rotor entries.</field>
      <field type="uint8_t" name="iterations">Stage-1 iterations.</field>
      <field type="uint8_t" name="iterations_refined">Stage-2 iterations.</field>
      <field type="float" name="residual">Norm of w_des - Q lambda after allocation.</field>
      <field type="float" name="f_min">Guaranteed minimum control force, free rolls (eq 7).</field>
      <field type="float" name="tau_min" units="N.m">Guaranteed minimum control torque, free rolls (eq 10).</field>
      <field type="float" name="f_min_fixed_roll">f'_min with the rolls fixed (eq 77).</field>
      <field type="float" name="tau_min_fixed_roll" units="N.m">tau'_min with the rolls fixed (eq 78).</field>
      <field type="float[8]" name="thrust" units="N">lambda per rotor module.</field>
      <field type="float[8]" name="phi" units="rad">Gimbal roll command per rotor.</field>
      <field type="float[8]" name="theta" units="rad">Gimbal pitch command per rotor.</field>
      <field type="float[3]" name="pos_error" units="m">CoG position error e_r, NED.</field>
      <field type="float[3]" name="att_error" units="rad">Attitude error e_R, FRD.</field>
      <field type="float[3]" name="cog_target" units="m">CoG position target, NED.</field>
      <field type="float" name="yaw_target" units="rad">Yaw target (NED heading).</field>
      <field type="float[6]" name="wrench_des">Desired wrench w_des (force N, torque Nm), CoG frame FRD.</field>
      <extensions/>
      <field type="float" name="s2_withheld">Norm of w_des - w_2: the part of the D terms the bounded stage 2 (ALLOC_S2_GAIN) did not realise; 0 when the bound is off or with the conventional method.</field>
      <field type="float" name="s2_joint_load" units="N.m">Norm of the joint torques of the stage-2 increment beyond the rigid-body share (ALLOC_S2_JOINT); 0 when off.</field>
      <field type="float" name="sing_offset" units="rad">Roll offset of eq 86 applied by singularity avoidance (signed; 0 when none).</field>
      <field type="int8_t" name="sing_rotor">Rotor (0-based) that singularity avoidance offsets (eq 86), also while no offset is needed (sing_offset 0); -1 when avoidance did not run or no rotor can be offset.</field>
    </message>
    <message id="50011" name="DRAGON_JOINT_STATUS">
      <description>Joint angles, targets and torques, in joint order.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
      <field type="uint8_t" name="n_joints">Number of valid entries.</field>
      <field type="char[16]" name="pose">Current or last target pose name.</field>
      <field type="float[12]" name="q" units="rad">Measured joint angles.</field>
      <field type="float[12]" name="q_target" units="rad">Commanded joint angles.</field>
      <field type="float[12]" name="torque" units="N.m">Measured joint torque.</field>
      <field type="float[12]" name="torque_static" units="N.m">Static joint torque predicted by eq 21.</field>
      <extensions/>
      <field type="uint8_t" name="torque_off" enum="DRAGON_SERVO_TORQUE_OFF" display="bitmask">Servos whose torque is off (MAV_CMD_DRAGON_SERVO_TORQUE); 0 when every servo holds.</field>
    </message>
    <message id="50012" name="DRAGON_LOOP_STATUS">
      <description>Fixed-rate loop statistics over the last second (like ArduPilot's PM).</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
      <field type="float" name="rate_hz" units="Hz">Configured loop rate.</field>
      <field type="uint32_t" name="ticks">Ticks in the window.</field>
      <field type="uint32_t" name="long_loops">Ticks longer than 1.2 periods.</field>
      <field type="uint32_t" name="overruns">Deadlines missed.</field>
      <field type="float" name="tick_us_p50" units="us">Median tick time.</field>
      <field type="float" name="tick_us_p99" units="us">99th percentile tick time.</field>
      <field type="float" name="tick_us_max" units="us">Longest tick.</field>
      <field type="uint64_t" name="ticks_total">Ticks since start.</field>
      <field type="uint64_t" name="overruns_total">Overruns since start.</field>
    </message>
    <message id="50013" name="DRAGON_WRENCH_ESTIMATE">
      <description>Estimated external wrench (eq 104), force NED, torque FRD, and object mass estimate (eq 105).</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
      <field type="float[3]" name="force" units="N">Estimated external force, NED.</field>
      <field type="float[3]" name="torque" units="N.m">Estimated external torque, CoG frame FRD.</field>
      <field type="float" name="object_mass" units="kg">Estimated grasped object mass (0 when none).</field>
    </message>
    <message id="50014" name="DRAGON_GRASP_STATUS">
      <description>Grasp planner status.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
      <field type="uint8_t" name="phase">0 idle, 1 approach (open the form, close the first and last yaw joints), 2 contact (Alg. 2 mass estimation), 3 hold (transport), 4 release.</field>
      <field type="float" name="contact_force" units="N">Desired contact normal force.</field>
      <field type="float[8]" name="internal_force_norm" units="N">Norm of f_in per rotor.</field>
      <field type="float" name="object_mass" units="kg">Object mass in the model.</field>
      <extensions/>
      <field type="uint8_t" name="contact">1 while the object is held (contact detected, not lost).</field>
      <field type="float[8]" name="joint_torque_planned" units="N.m">Joint torques planned with the internal wrench (eqs 90-93), joint vector order.</field>
      <field type="float[8]" name="joint_torque_joint_only" units="N.m">Joint torques the grasp would need without it (F_in = 0).</field>
      <field type="float[8]" name="joint_torque_measured" units="N.m">Joint torques as the servos report them.</field>
      <field type="float[3]" name="object_position" units="m">Position of the scene object as the motion capture measures it, NED (NaN when none is tracked).</field>
    </message>
    <message id="50015" name="DRAGON_MANIPULATION_STATUS">
      <description>Object manipulation planner status.</description>
      <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
      <field type="uint8_t" name="phase">0 idle, 1 approach, 2 contact, 3 move, 4 reset, 5 done.</field>
      <field type="float[3]" name="object_position" units="m">Object position, NED.</field>
      <field type="float" name="object_yaw" units="rad">Object yaw.</field>
      <field type="float[3]" name="ee_target" units="m">End-effector target, NED.</field>
      <extensions/>
      <field type="float[3]" name="model_force" units="N">Modelled contact force on the robot (eq 177), NED: what the allocation compensates; compare DRAGON_WRENCH_ESTIMATE.</field>
      <field type="float" name="e_r" units="m">Object position error along n_1 (eq 171).</field>
      <field type="float" name="e_psi" units="rad">Object yaw error (eq 172).</field>
      <field type="float[2]" name="goal" units="m">Object goal position, NED north and east.</field>
      <field type="float" name="goal_yaw" units="rad">Object goal yaw, NED heading.</field>
      <field type="float" name="qp_us_p50" units="us">Median planning QP solve time of this manipulation.</field>
      <field type="float" name="qp_us_p99" units="us">99th percentile planning QP solve time of this manipulation.</field>
      <field type="uint16_t" name="qp_failures">Planning steps whose QP did not converge (not applied).</field>
      <field type="uint8_t" name="contact_lost">Times the plate stopped following the end effector (each aborts).</field>
      <field type="uint8_t" name="object_feedback">1 object-pose feedback on (eqs 171-172), 0 previous planning.</field>
      <field type="float[3]" name="ee_position" units="m">Measured end-effector position (mocap root pose, measured joints), NED.</field>
    </message>
    <message id="50020" name="DRAGON_TRANSFORM_REQUEST">
      <description>Transform to a named pose (GCS -> vehicle); answered by COMMAND_ACK with command MAV_CMD_DRAGON_TRANSFORM.</description>
      <field type="uint8_t" name="target_system">System ID.</field>
      <field type="uint8_t" name="target_component">Component ID.</field>
      <field type="char[16]" name="pose">Pose name as in the robot description.</field>
      <field type="float" name="duration" units="s">Minimum duration, 0 = as fast as limits allow.</field>
    </message>
  </messages>
</mavlink>
