"""Marker sets: the labels a lab's protocol uses, and how to draw them."""
