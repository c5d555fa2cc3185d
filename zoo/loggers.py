"""SB3 loggers of a run: one per agent and one for the team, with CSV files that a resumed run continues."""

import csv
import importlib.util
import os

from stable_baselines3.common.logger import CSVOutputFormat, KVWriter, Logger, make_output_format

from zoo.utils import ZooError

TIMESTEPS_KEY = "time/total_timesteps"


class ResumableCSVOutputFormat(CSVOutputFormat):
    """
    SB3's CSV writer that continues an existing file: rows logged after ``keep_until`` timesteps are dropped
    (they belong to the part of a killed run that its last checkpoint does not contain) and new rows are appended.

    :param filename: The CSV file.
    :param keep_until: Keep the rows whose ``time/total_timesteps`` is at most this; ``None`` starts a new file.
    """

    def __init__(self, filename: str, keep_until: int | None = None):
        if keep_until is None or not os.path.isfile(filename):
            super().__init__(filename)
            return
        with open(filename, newline="") as file:
            rows = list(csv.reader(file))
        header, body = (rows[0], rows[1:]) if rows else ([], [])
        column = header.index(TIMESTEPS_KEY) if TIMESTEPS_KEY in header else None
        kept = [row for row in body if column is None or (row[column] != "" and float(row[column]) <= keep_until)]
        with open(filename, "w", newline="") as file:
            writer = csv.writer(file, lineterminator="\n")
            if header:
                writer.writerow(header)
            writer.writerows(kept)
        self.file = open(filename, "r+")  # noqa: SIM115 (kept open for the run, like SB3's CSV writer)
        self.file.seek(0, os.SEEK_END)
        self.keys = header
        self.separator = ","
        self.quotechar = '"'


def run_logger(
    folder: str, tensorboard_folder: str | None = None, stdout: bool = False, keep_until: int | None = None
) -> Logger:
    """
    A logger writing ``<folder>/progress.csv``, optionally TensorBoard events and the console.

    :param folder: Folder of ``progress.csv``.
    :param tensorboard_folder: Folder of the TensorBoard event files (``None``: no TensorBoard).
    :param stdout: Also print the logged values.
    :param keep_until: When resuming: keep the CSV rows up to this many timesteps and append after them.
    :raises ZooError: When TensorBoard output is asked for but the ``tensorboard`` package is missing.
    """
    os.makedirs(folder, exist_ok=True)
    formats: list[KVWriter] = [ResumableCSVOutputFormat(os.path.join(folder, "progress.csv"), keep_until)]
    if tensorboard_folder is not None:
        if importlib.util.find_spec("tensorboard") is None:
            raise ZooError("-tb/--tensorboard-log needs the tensorboard package (pip install tensorboard)")
        formats.append(make_output_format("tensorboard", tensorboard_folder))
    if stdout:
        formats.append(make_output_format("stdout", folder))
    return Logger(folder=folder, output_formats=formats)
