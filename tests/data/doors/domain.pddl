; Rooms joined by doors; a door opens with a key of its colour.  Exercises hierarchical types,
; a domain constant (the master key), negative preconditions and equality.
(define (domain doors)
  (:requirements :strips :typing :negative-preconditions :equality)
  (:types place - object room hall - place key - object)
  (:constants master - key)
  (:predicates (at ?p - place) (link ?a ?b - place) (locked ?a ?b - place)
               (fits ?k - key ?a ?b - place) (holding ?k - key) (key-at ?k - key ?p - place)
               (broken ?k - key))
  (:action move
    :parameters (?from ?to - place)
    :precondition (and (at ?from) (link ?from ?to) (not (locked ?from ?to)) (not (= ?from ?to)))
    :effect (and (at ?to) (not (at ?from))))
  (:action pick
    :parameters (?k - key ?p - place)
    :precondition (and (at ?p) (key-at ?k ?p) (not (broken ?k)))
    :effect (and (holding ?k) (not (key-at ?k ?p))))
  (:action unlock
    :parameters (?k - key ?a ?b - place)
    :precondition (and (at ?a) (holding ?k) (fits ?k ?a ?b))
    :effect (and (not (locked ?a ?b)) (not (locked ?b ?a))))
  (:action master-unlock
    :parameters (?a ?b - place)
    :precondition (and (at ?a) (holding master) (locked ?a ?b))
    :effect (and (not (locked ?a ?b)) (not (locked ?b ?a))))
)
