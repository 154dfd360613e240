# The second review's defects, one test each: both endpoints of `sim serve --tcp` hear the slave, --store refuses
# what is not a settings file, temporary folders go away, the master's link refused by log/bench-motor, the UART
# tap split by direction, Ctrl-C/SIGTERM in a scripted console, the firmware's own limits, fresh modes in refusals,
# reconnect keeping the URL that worked. Stepped simulators only: nothing here waits on the wall clock.
import io
import os
import socket

from ddr import console, console_slave
from sim.endpoint import PtyEndpoint
from sim.slave_sim import SlaveSim

SLOW_ACK = console.open_serial(ack_timeout_s=5.0, retries=1)


def test_the_pty_still_hears_the_slave_while_a_tcp_client_is_connected(tmp_path):
    ep = PtyEndpoint(SlaveSim(link=True, store_path=str(tmp_path / "slave.json")), tcp_port=0)
    path = ep.start()
    client = socket.create_connection(("127.0.0.1", ep.tcp.port))
    try:
        while ep.tcp.conn is None:  # accepted by the endpoint's thread between two steps
            ep.advance(0.0)
        out = io.StringIO()
        s = console.Session([console_slave.TABLE], SLOW_ACK, path, out=out, sleep=ep.advance, keepalive_hz=0)
        s.connect()
        try:
            assert s.execute("arm") and s.execute("disarm")
        finally:
            s.close()
        assert out.getvalue().splitlines() == ["mode ARMED", "mode DISARMED"]
        client.settimeout(5.0)
        assert client.recv(4096)  # ... and the TCP client heard the same slave
    finally:
        client.close()
        ep.close()


def test_sim_serve_store_refuses_a_folder_and_a_file_that_is_not_slave_settings(tmp_path, capsys):
    from ddr.cli import main
    from slave.store import Store

    assert main(["sim", "serve", "--store", str(tmp_path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["ddr: error: --store %s: a folder; give the settings file's name (e.g. %s/slave.json)"
                   % (tmp_path, tmp_path)]
    model = tmp_path / "model.json"
    model.write_text('{"l": {"gain": 1.0}}')
    assert main(["sim", "serve", "--store", str(model)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["ddr: error: --store %s: not a slave settings file (it would be overwritten); give a new file's "
                   "name or one ddr sim serve wrote" % model]
    assert model.read_text() == '{"l": {"gain": 1.0}}'
    good = tmp_path / "slave.json"
    Store(os, str(good)).save({}, {"l": [1, 2, 3], "r": [1, 2, 3]})
    from ddr import serve
    serve._check_settings(str(good))  # the slave's own file is taken
    serve._check_settings(str(tmp_path / "new.json"))  # and a new one
