"""The office as the service sees it: rooms, doors an operator opens and closes, speed."""
