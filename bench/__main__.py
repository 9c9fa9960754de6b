"""`make bench`: every benchmark, each printing its own table."""
from bench import labelling, movements, queue

labelling.main([])
print()
movements.main([])
print()
queue.main([])
