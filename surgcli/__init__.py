"""surgcli: turn recordings of surgical-robot demonstrations into reusable robot skills.

The library is the product; the ``surg`` command line is a thin layer over it.
Heavy modules (numpy, pandas, pyarrow, scipy, cv2) are imported where they are
used, so that ``surg --help`` stays instant.
"""

__version__ = "0.1.0"
