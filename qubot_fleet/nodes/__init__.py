"""Processes: qubot, mainframe, qnet, router, launcher, replay. They move messages in and out."""
