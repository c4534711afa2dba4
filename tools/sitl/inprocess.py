"""The whole SITL loop in one process and one thread, for tests, profiling and debugging.

The bridge's Simulator and its MAVLink codec sit behind a real loopback TCP connection to the flight stack's own
SitlTransport, so every byte takes the same path as with `dragon sim` (frame encoding, the HAL's framing and
decoding, the actuator command); only the scheduling differs: `step()` runs one lockstep period of both sides in
turn (vehicle tick + between-ticks service, then the bridge answers with the next frame). No sync driver: tests
call the commander directly (the link's CommandHandler) and read the vehicle's state.
"""
from __future__ import annotations

import socket
from dataclasses import replace

from flightstack.runtime.vehicle import Vehicle, VehicleConfig
from hal.sitl import SitlTransport
from params.mavlink.wire import StreamDecoder
from sim_bridge.codec import FrameEncoder, command_from_message
from sim_bridge.simulator import SimConfig, Simulator
from tools.sitl.runner import board_sets


class InProcessSitl:
    """`Vehicle` + `Simulator` on loopback TCP in one thread. `gcs_urls` default: none but a local udpin on an
    ephemeral port (the link needs one). `sim_desc`: the robot the simulator flies when it differs from the
    flight stack's description `desc` (same links and joints), like `dragon sitl --sim-robot`."""

    def __init__(self, desc, registry, sim_config: SimConfig | None = None, seed: int = 0, scene: str = "empty",
                 gcs_urls=None, warm_up: bool = True, sim_desc=None):
        rate = float(registry.get("LOOP_RATE_HZ"))
        cfg = sim_config or SimConfig(rate_hz=rate)
        # the ideal world inverts the flight stack's ESC map as its driver will compute it (ESC_V_BLEND)
        cfg = replace(cfg, esc_voltage_blend=bool(registry.get("ESC_V_BLEND")))
        self.sim = Simulator(sim_desc if sim_desc is not None else desc, scene, cfg, seed=seed)
        for setting in board_sets(cfg.profile):  # the simulated board's, as dragon sitl (unless the caller chose)
            name, value = setting.split("=")
            if name not in registry.changed_from_default():
                registry.set(name, float(value))
        self.encoder = FrameEncoder(cfg.sensors.mocap_position_noise, cfg.sensors.mocap_attitude_noise)
        self.decoder = StreamDecoder()
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(1)
        port = self.listener.getsockname()[1]
        self.transport = SitlTransport("127.0.0.1", port, desc)
        self.vehicle = Vehicle(desc, registry, self.transport,
                               VehicleConfig(gcs_urls=gcs_urls or ["udpin:127.0.0.1:0"]))
        if warm_up:
            self.vehicle.warm_up()
        self.transport.connect(timeout=5.0)
        self.conn, _ = self.listener.accept()
        self.conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.conn.settimeout(5.0)
        self.frame = None
        self._send_frame(self.sim.last_frame)
        self.vehicle.loop_clock0 = 0.0

    def _send_frame(self, frame) -> None:
        self.conn.sendall(self.encoder.encode(frame, lockstep=True))

    def _read_command(self):
        while True:
            for msg in self.decoder.feed(self.conn.recv(65536)):
                if msg.get_type() == "DRAGON_ACTUATOR_COMMAND":
                    return command_from_message(msg, self.sim.n_fans, self.sim.n_servos)

    @property
    def now(self) -> float:
        return self.sim.time

    def step(self) -> None:
        """One period: the vehicle ticks on the frame the bridge sent, then the bridge steps with its command."""
        v = self.vehicle
        self.frame = self.transport.next_frame(timeout=5.0)
        v.tick([self.frame], self.frame.t)
        v.between(self.frame.t)
        cmd = self._read_command()
        self._send_frame(self.sim.step(cmd))

    def run_for(self, seconds: float, until=None) -> bool:
        """Step `seconds` of simulation time, or until `until()` holds (then True)."""
        t_end = self.sim.time + seconds
        while self.sim.time < t_end - 1e-9:
            self.step()
            if until is not None and until():
                return True
        return False

    def close(self) -> None:
        self.vehicle.close()
        for s in (self.conn, self.listener):
            s.close()
