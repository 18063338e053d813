"""Python peer of the fountain's iceoryx2 services: the payload structs (same layout and
type names as src/transport/iox2.rs and src/frame.rs), a reader and a writer.

As a script:
    python iox2_peer.py read PREFIX FRAMES [--hold SECONDS] [--positions FILE]
prints one JSON line per frame ({"step", "count", "lost", "max_z"}); with --hold it keeps
the last sample borrowed, prints "HOLDING <step>" and sleeps (to be killed mid-read).
"""

import ctypes
import json
import sys
import time

import iceoryx2 as iox2


class Particle(ctypes.Structure):
    """`fountain::frame::Particle`: 32 bytes."""

    _fields_ = [
        ("x", ctypes.c_float),
        ("y", ctypes.c_float),
        ("z", ctypes.c_float),
        ("density", ctypes.c_float),
        ("vx", ctypes.c_float),
        ("vy", ctypes.c_float),
        ("vz", ctypes.c_float),
        ("rgb", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "FountainParticle"


class FrameHeader(ctypes.Structure):
    _fields_ = [
        ("step", ctypes.c_uint64),
        ("sim_time_ns", ctypes.c_uint64),
        ("particle_count", ctypes.c_uint32),
        ("layout_version", ctypes.c_uint32),
        ("pump_speed", ctypes.c_float),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "FountainFrameHeader"


class Density(ctypes.Structure):
    _fields_ = [
        ("step", ctypes.c_uint64),
        ("sim_time_ns", ctypes.c_uint64),
        ("particle_count", ctypes.c_uint32),
        ("rest_density", ctypes.c_float),
        ("mean_density", ctypes.c_float),
        ("max_density", ctypes.c_float),
        ("mean_error", ctypes.c_float),
        ("max_error", ctypes.c_float),
        ("solver_iterations", ctypes.c_uint32),
        ("pump_speed", ctypes.c_float),
        ("step_time", ctypes.c_float),
        ("real_time_factor", ctypes.c_float),
        ("rejected_inputs", ctypes.c_uint32),
        ("signed_error", ctypes.c_float),
        ("volume", ctypes.c_float),
        ("substeps", ctypes.c_uint32),
        ("health", ctypes.c_uint32),
        ("asleep_count", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "FountainDensity"


class InputHeader(ctypes.Structure):
    """User header of every pump and note sample (layout 2): the publisher's sequence
    number, 0 for its first sample and one more for each after (the node counts the
    gaps as inputs lost)."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("layout_version", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "FountainInputHeader"


LAYOUT_VERSION = 2


class PumpCommand(ctypes.Structure):
    _fields_ = [
        ("mode", ctypes.c_uint32),
        ("speed", ctypes.c_float),
        ("jitter", ctypes.c_float),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "FountainPumpCommand"


class Note(ctypes.Structure):
    _fields_ = [
        ("stamp_ns", ctypes.c_int64),
        ("pitch", ctypes.c_float),
        ("loudness", ctypes.c_float),
        ("duration", ctypes.c_float),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "FountainNote"


assert ctypes.sizeof(Particle) == 32 and ctypes.sizeof(FrameHeader) == 32
assert ctypes.sizeof(Density) == 80 and ctypes.sizeof(PumpCommand) == 16
assert ctypes.sizeof(Note) == 24 and ctypes.sizeof(InputHeader) == 16


def _name(prefix, service):
    return iox2.ServiceName.new(f"{prefix}/{service}")


def _retry(open_fn, timeout=20.0):
    """Opens a service that the node may not have created yet."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return open_fn()
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


class Reader:
    """Blocks on `<prefix>/frame_ready` and takes `<prefix>/particles` samples."""

    def __init__(self, prefix, timeout=20.0):
        self.node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
        particles = _retry(
            lambda: self.node.service_builder(_name(prefix, "particles"))
            .publish_subscribe(iox2.Slice[Particle])
            .user_header(FrameHeader)
            .open(),
            timeout,
        )
        density = _retry(
            lambda: self.node.service_builder(_name(prefix, "density"))
            .publish_subscribe(Density)
            .open(),
            timeout,
        )
        event = _retry(
            lambda: self.node.service_builder(_name(prefix, "frame_ready"))
            .event()
            .open(),
            timeout,
        )
        self.subscriber = particles.subscriber_builder().create()
        self.density_subscriber = density.subscriber_builder().create()
        self.listener = event.listener_builder().create()
        self.waitset = iox2.WaitSetBuilder.new().create(iox2.ServiceType.Ipc)
        self.guard = self.waitset.attach_notification(self.listener)
        self.last_step = None
        self.lost = 0

    def next_sample(self, timeout=10.0):
        """The next particles sample (blocking on the WaitSet); raises on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            sample = self.subscriber.receive()
            if sample is not None:
                step = sample.user_header().contents.step
                if self.last_step is not None and step > self.last_step + 1:
                    self.lost += step - self.last_step - 1
                self.last_step = step
                return sample
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no frame within the timeout")
            self.waitset.wait_and_process_with_timeout(
                iox2.Duration.from_millis(max(1, int(min(left, 0.5) * 1000)))
            )
            self.listener.try_wait()

    def next_frame(self, timeout=10.0):
        """(header, particles) copied out of shared memory."""
        sample = self.next_sample(timeout)
        header = FrameHeader.from_buffer_copy(sample.user_header().contents)
        particles = particles_of(sample, header)
        copy = (Particle * header.particle_count)()
        ctypes.memmove(copy, particles, ctypes.sizeof(copy))
        del sample
        return header, copy

    def densities(self):
        """Every queued Density (copied)."""
        out = []
        while True:
            s = self.density_subscriber.receive()
            if s is None:
                return out
            out.append(Density.from_buffer_copy(s.payload().contents))


def particles_of(sample, header):
    """The sample's particles, mapped in place (no copy). The 0.10 binding reports the
    slice length of a Rust-published slice in bytes, so the header's count is used."""
    n = header.particle_count
    return (Particle * n).from_address(sample.payload().as_ptr())


class InputPublisher:
    """A publisher of one input that numbers its samples (InputHeader.sequence)."""

    def __init__(self, service):
        self.publisher = service.publisher_builder().create()
        self.sent = 0

    def send(self, payload):
        sample = self.publisher.loan_uninit()
        header = sample.user_header().contents
        header.sequence = self.sent
        header.layout_version = LAYOUT_VERSION
        header.reserved = 0
        sample.write_payload(payload).send()
        self.sent += 1


def input_service(node, prefix, service, payload, header=InputHeader):
    """Opens `<prefix>/<service>` (pump or note) with the node's layout."""
    builder = node.service_builder(_name(prefix, service)).publish_subscribe(payload)
    if header is not None:
        builder = builder.user_header(header)
    return builder.open()


class Writer:
    """Sends pump commands and notes on `<prefix>/pump` and `<prefix>/note`."""

    def __init__(self, prefix, timeout=20.0):
        self.node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
        pump = _retry(lambda: input_service(self.node, prefix, "pump", PumpCommand), timeout)
        note = _retry(lambda: input_service(self.node, prefix, "note", Note), timeout)
        self.pump = InputPublisher(pump)
        self.note = InputPublisher(note)

    def send_pump(self, mode, speed, jitter=0.0):
        self.pump.send(PumpCommand(mode=mode, speed=speed, jitter=jitter))

    def send_note(self, pitch, loudness=1.0, duration=0.0):
        self.note.send(
            Note(stamp_ns=time.time_ns(), pitch=pitch, loudness=loudness, duration=duration)
        )


def main(argv):
    if len(argv) < 3 or argv[0] != "read":
        print(__doc__, file=sys.stderr)
        return 2
    prefix, frames = argv[1], int(argv[2])
    hold = None
    positions = None
    rest = argv[3:]
    while rest:
        flag, value, rest = rest[0], rest[1], rest[2:]
        if flag == "--hold":
            hold = float(value)
        elif flag == "--positions":
            positions = value
        else:
            print(f"unknown flag {flag}", file=sys.stderr)
            return 2
    reader = Reader(prefix)
    sample = None
    for _ in range(frames):
        sample = None  # give the previous sample back before taking the next
        sample = reader.next_sample()
        header = sample.user_header().contents
        particles = particles_of(sample, header)
        max_z = max(p.z for p in particles)
        print(
            json.dumps(
                {
                    "step": header.step,
                    "count": header.particle_count,
                    "lost": reader.lost,
                    "max_z": max_z,
                    "layout_version": header.layout_version,
                }
            ),
            flush=True,
        )
        if positions:
            with open(positions, "wb") as f:
                for p in particles:
                    f.write(ctypes.c_float(p.x))
                    f.write(ctypes.c_float(p.y))
                    f.write(ctypes.c_float(p.z))
    if hold is not None:
        print(f"HOLDING {sample.user_header().contents.step}", flush=True)
        time.sleep(hold)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
