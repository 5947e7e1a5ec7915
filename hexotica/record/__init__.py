"""Recordings of a run (MCAP, ROS 2 messages), reading them back, and the robot's URDF.

    async with hexotica.simulated_robot() as robot, Recorder(robot, "run.mcap"):
        await robot.walk()
        await robot.wait(seconds=10)
    rec = read_recording("run.mcap")          # rec.snapshots, rec.transactions, rec.summary
    rec.twists                                # the measured (and true) body twist

docs/recording.md lists the topics and their types.
"""

from hexotica.record.mcap_writer import Recorder, RecordingError
from hexotica.record.reader import Recording, RecordingReadError, TwistSample, read_recording
from hexotica.record.urdf import urdf

__all__ = ["Recorder", "Recording", "RecordingError", "RecordingReadError", "TwistSample",
           "read_recording", "urdf"]
