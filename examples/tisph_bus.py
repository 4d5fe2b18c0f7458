"""What the Python examples share: a zenoh session beside a tisph run, and the
run's messages decoded and checked as the README's wire protocol says.

    with tisph_bus.Run("demo", "tcp/127.0.0.1:7449", {"request": ("step/request", "step_request")}) as run:
        publisher = run.session.declare_publisher(run.key("step/bodies/controller"))
        run.announce("controller")
        while True:
            kind, message = run.receive(timeout=30)   # raises End when the run is over

Needs `pip install eclipse-zenoh cbor2`.
"""

import argparse
import queue
import sys

import cbor2
import zenoh

PROTOCOL_VERSION = 1


def arguments(doc, name_help):
    """An argument parser described by the first line of `doc`, with the
    options every example takes: --run-id, --connect and --name."""
    p = argparse.ArgumentParser(description=doc.split("\n")[0])
    p.add_argument("--run-id", required=True)
    p.add_argument("--connect", default="tcp/127.0.0.1:7449", help="the fluid node's endpoint")
    p.add_argument("--name", default="controller", help=name_help)
    return p


class End(Exception):
    """The run is over for this node: `code` 0 when it ended, 1 when the fluid node died or fell silent."""

    def __init__(self, code, reason):
        super().__init__(reason)
        self.code = code


class Run:
    """A peer session connected to the fluid node at `connect`, subscribed to
    `topics` ({name: (key under tisph/<run>/, message kind)}), the diagnostics
    and the fluid node's liveliness token."""

    def __init__(self, run_id, connect, topics, who="controller"):
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("connect/endpoints", f'["{connect}"]')
        conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.run_id = run_id
        self.who = who
        self.inbox = queue.Queue()
        self.session = zenoh.open(conf)
        put = lambda kind: lambda s: self.inbox.put((kind, str(s.key_expr), s.kind, s.payload.to_bytes()))
        self.kinds = {**topics, "diagnostics": ("diagnostics", "diagnostics")}
        self.subscribers = [
            self.session.declare_subscriber(self.key(key), put(name)) for name, (key, _) in self.kinds.items()
        ]
        self.subscribers.append(
            self.session.liveliness().declare_subscriber(self.key("alive/fluid"), put("alive"), history=True)
        )
        self.token = None

    def key(self, suffix):
        """The key `tisph/<run>/<suffix>`."""
        return f"tisph/{self.run_id}/{suffix}"

    def announce(self, name):
        """Declares this node's liveliness token `alive/<name>`: do it last, so
        that a node waiting for it finds the subscriptions in place."""
        self.token = self.session.liveliness().declare_token(self.key(f"alive/{name}"))

    def envelope(self, kind, step, time, **fields):
        """A message of this run as its CBOR payload."""
        header = {"version": PROTOCOL_VERSION, "run_id": self.run_id, "step": step, "time": time}
        return cbor2.dumps({"kind": kind, "message": {"header": header, **fields}})

    def receive(self, timeout):
        """The next message of the run on one of the topics, as (topic name,
        message). Payloads that are malformed, of another kind, version or run are
        reported on stderr and skipped; raises End when the diagnostics end
        the run, the fluid node's token disappears or nothing comes for
        `timeout` seconds."""
        while True:
            try:
                kind, key, sample_kind, payload = self.inbox.get(timeout=timeout)
            except queue.Empty:
                raise End(1, f"no message from the fluid node for {timeout} s")
            if kind == "alive":
                if sample_kind == zenoh.SampleKind.DELETE:
                    raise End(1, "the fluid node died")
                continue
            try:
                envelope = cbor2.loads(payload)
                message = envelope["message"]
                header = message["header"]
            except Exception as e:  # a malformed payload is reported, never used
                print(f"{self.who}: rejected a payload on {key}: {e}", file=sys.stderr)
                continue
            if envelope["kind"] != self.kinds[kind][1]:
                print(f"{self.who}: ignoring a {envelope['kind']} message on {key}", file=sys.stderr)
                continue
            if header["version"] != PROTOCOL_VERSION or header["run_id"] != self.run_id:
                print(f"{self.who}: ignoring {envelope.get('kind')} of version {header['version']}, "
                      f"run {header['run_id']}", file=sys.stderr)
                continue
            if kind == "diagnostics":
                if message["status"] != "running":
                    raise End(0, f"the run ended at step {header['step']}: {message['status']}")
                continue
            return kind, message

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.session.close()
