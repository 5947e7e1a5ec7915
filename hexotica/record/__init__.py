"""Recordings of a run (MCAP, ROS 2 messages), reading them back, and the robot's URDF.

    async with hexotica.simulated_robot() as robot, Recorder(robot, "run.mcap"):
        await robot.walk()
        await robot.wait(seconds=10)
    rec = read_recording("run.mcap")          # rec.snapshots, rec.transactions, rec.summary

docs/recording.md lists the topics and their types.
"""

from hexotica.record.mcap_writer import Recorder, RecordingError
from hexotica.record.reader import Recording, RecordingReadError, read_recording
from hexotica.record.urdf import urdf

__all__ = ["Recorder", "Recording", "RecordingError", "RecordingReadError", "read_recording",
           "urdf"]
