"""MAVLink sequence numbers are per link: a ground station sees no gap for replies the vehicle sent to another
link, so its loss figure counts only its own link's losses (tools/gcs/client.py LinkStats)."""
from flightstack.link import GcsLink, VehicleTelemetry
from flightstack.link.dialect import mavlink as d
from flightstack.parameters import ParameterRegistry
from tools.gcs.client import LinkStats

from .test_link_support import MemoryTransport, SimpleCommander


def test_each_link_numbers_its_own_packets():
    a, b = MemoryTransport(), MemoryTransport()
    link = GcsLink([a, b], ParameterRegistry(), SimpleCommander())
    enc = d.MAVLink(None, srcSystem=255, srcComponent=190)
    tel = VehicleTelemetry()
    t = 0.0
    for k in range(300):
        t += 0.01
        if k % 10 == 0:   # link b asks for the parameter list: many replies on b only
            b.feed(d.MAVLink_param_request_list_message(1, 1).pack(enc))
        link.service(t, tel)
    link.close()
    on_a, on_b = a.sent_messages(), b.sent_messages()
    assert len(on_b) > len(on_a) + 50                 # b got its replies on top of the telemetry
    for msgs in (on_a, on_b):
        seqs = [m.get_seq() for m in msgs]
        assert all((y - x) % 256 == 1 for x, y in zip(seqs, seqs[1:]))
        stats = LinkStats()
        for m in msgs:
            stats.feed(m)
        assert stats.lost == 0 and stats.received == len(msgs)
