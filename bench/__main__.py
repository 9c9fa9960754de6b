"""`make bench`: every benchmark, each printing its own table."""
from bench import labelling

labelling.main()
