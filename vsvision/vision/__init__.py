"""The LED vision pipeline (no PyBullet here): fields, blob detection, window tracking,
labelling and the ``extract`` tool.

Import the submodules directly: :mod:`.fields`, :mod:`.detect`, :mod:`.track`, :mod:`.label`,
:mod:`.readers`, :mod:`.pipeline`, :mod:`.synthetic`.
"""
