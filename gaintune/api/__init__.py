"""Tuning service: FastAPI app, job queue, storage, workers."""
