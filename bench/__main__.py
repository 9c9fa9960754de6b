"""`make bench`: every benchmark, each printing its own table."""
from bench import labelling, queue

labelling.main([])
print()
queue.main([])
