"""rosbag2 bags with MCAP storage: writer, tolerant reader, metadata.yaml, CDR decoding.

No ROS import in this package (the recorder and replay nodes in :mod:`rotor_twin.ros` use it).

- :class:`BagWriter` - a bag directory (``metadata.yaml`` + ``NAME_<i>.mcap``), chunked,
  crash-safe (:mod:`rotor_twin.bag.mcap_writer`), split by size / duration.
- MCAP itself, as the mcap library lays it out: :mod:`~rotor_twin.bag.records` (the opcodes
  and one type per record, each with one encoder and one decoder),
  :mod:`~rotor_twin.bag.summary`, :mod:`~rotor_twin.bag.mcap_writer`,
  :mod:`~rotor_twin.bag.mcap_reader`, :mod:`~rotor_twin.bag.repair`.
- :class:`BagReader` - a bag directory or ``.mcap`` file, also a killed recorder's; messages in
  log-time order; :meth:`BagReader.decode` turns CDR into dicts from the stored schema.
- :func:`repair` - give killed files their summary and rewrite ``metadata.yaml``.

See ``docs/recording.md``.
"""

from rotor_twin.bag.cdr import CdrError, Decoder
from rotor_twin.bag.reader import BagMessage, BagReader, TopicSummary, format_info, open_bag
from rotor_twin.bag.repair import repair_bag as repair
from rotor_twin.bag.writer import BagWriter, Topic, prepare_directory

__all__ = [
    "BagWriter",
    "BagReader",
    "BagMessage",
    "Topic",
    "TopicSummary",
    "Decoder",
    "CdrError",
    "format_info",
    "open_bag",
    "repair",
    "prepare_directory",
]
